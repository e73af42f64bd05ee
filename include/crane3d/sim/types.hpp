// crane3d: what every integration back end shares: the method names, the options, the
// results, the typed errors and the validation of a problem (model, x0, t_grid, U, cost,
// options). The back ends (sim/cvodes/*.hpp, sim/erk/integrator.hpp) implement
// simulate / evaluateCost / costGradient on these types; integrate.hpp dispatches on
// SolverOptions::method.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <limits>
#include <new>
#include <optional>
#include <stdexcept>
#include <string>

#include "crane3d/model/crane.hpp"
#include "crane3d/sim/cost.hpp"

namespace crane3d {

// bdf, adams: CVODES (variable order multistep, Newton with the analytic Jacobian).
// dop853, dopri5: the explicit embedded Runge-Kutta back end (sim/erk/integrator.hpp).
enum class Method : int { bdf = 0, adams = 1, dop853 = 2, dopri5 = 3 };

inline const char* methodName(Method m) noexcept {
  switch (m) {
    case Method::bdf:
      return "bdf";
    case Method::adams:
      return "adams";
    case Method::dop853:
      return "dop853";
    case Method::dopri5:
      return "dopri5";
  }
  return "unknown";
}

// Throws std::invalid_argument naming the accepted values.
inline Method methodFromName(const std::string& s) {
  for (Method m : {Method::bdf, Method::adams, Method::dop853, Method::dopri5})
    if (s == methodName(m)) return m;
  throw std::invalid_argument("method must be 'bdf', 'adams', 'dop853' or 'dopri5', got '" + s +
                              "'");
}

inline bool isExplicit(Method m) noexcept {
  return m == Method::dop853 || m == Method::dopri5;
}

struct SolverOptions {
  Method method = Method::bdf;  // see Method
  double rtol = 1e-8;           // relative tolerance
  double atol = 1e-10;          // absolute tolerance, all states
  // per-state absolute tolerance (overrides atol); the model's nx entries
  std::optional<Eigen::VectorXd> atol_state;
  long max_steps = 1000000;  // limit on steps of one pass, all intervals together
  // CVODES: start each interval with the previous interval's last step size instead of
  // the solver's estimate. Measured on `transfer` it does not pay: after a control jump
  // the restart is limited by the order ramp-up through the velocity transient, not by
  // the first step (10,134 steps carried vs 10,037 not), so it is off by default. The
  // explicit methods always carry the step (scaled by restart_factor).
  bool carry_step = false;
  double h_init = 0.0;  // first step on interval 0 (0: the solver's estimate)
  double h_max = 0.0;   // largest step (0: unlimited)
  // Explicit methods: the first step of an interval is restart_factor times the step the
  // controller proposed at the end of the last one. Most rejected steps are an
  // interval's first (the control jump changes F); see docs/integration.md.
  double restart_factor = 0.15;
  // Explicit methods: at each interval's start, bound h rho <= stability_bound times the
  // method's stability limit (rho: a bound on the spectral radius of dF/dx there). The
  // error estimate cannot see the stiff modes where nothing moves (at rest, or in any
  // steady motion): unbounded, the step there grows to the whole interval, which gives
  // the right x+ but step sensitivities and adjoint gradients that grow like
  // |R(h lambda)|^n. Below 1 it keeps them stable; smaller values make the stiff modes'
  // sensitivities more accurate at rest (0.25: ~1e-7 for DOP853 at dt = 5 ms) and cost
  // steps where the problem is stiff. 0 turns the bound off.
  double stability_bound = 0.8;
  // The rope may not come closer to the horizontal than 1 - sin^2 a_x - sin^2 a_y =
  // cos^2 a >= horizontal_margin. There the angle coordinates are singular and a solver
  // would creep towards it with ever smaller steps; instead the pass ends with an
  // IntegrationDomainError (rope_horizontal) as soon as it gets there. 0 turns it off.
  double horizontal_margin = 1e-6;
  long checkpoint_steps = 0;   // CVODES adjoint: steps between checkpoints; 0: adaptive
  bool param_gradient = true;  // compute dJ/dp (costs one dF/dp^T lambda per evaluation)
  // Bound on what a gradient keeps for its backward pass [bytes]. Past it the forward
  // pass keeps only the interval starts and the backward pass recomputes the tapes block
  // by block (one more forward pass). A request whose interval starts alone do not fit
  // raises std::bad_alloc (MemoryError in Python) before integrating.
  double memory_limit = 512.0 * 1024 * 1024;
  // Fixed-size vector kernels and LU (sundials_fixed.hpp) instead of SUNDIALS' generic
  // serial ones: same arithmetic, a fraction of the overhead. Off only for comparison.
  bool fixed_kernels = true;
};

struct SolverStats {
  long steps = 0;              // accepted steps
  long rhs_evals = 0;          // evaluations of F
  long jac_evals = 0;          // evaluations of dF/dx (explicit methods: backward stages)
  long lin_setups = 0;         // CVODES only
  long err_test_fails = 0;     // rejected steps (error test)
  long nonlin_iters = 0;       // CVODES only
  long nonlin_conv_fails = 0;  // CVODES only
  long restarts = 0;           // intervals started (N per pass)
  long stiff_steps = 0;        // explicit methods: steps whose h |lambda| is at the stability limit
  long recomputed_steps = 0;   // steps integrated again to rebuild tapes under memory_limit

  SolverStats& operator+=(const SolverStats& o) {
    steps += o.steps;
    rhs_evals += o.rhs_evals;
    jac_evals += o.jac_evals;
    lin_setups += o.lin_setups;
    err_test_fails += o.err_test_fails;
    nonlin_iters += o.nonlin_iters;
    nonlin_conv_fails += o.nonlin_conv_fails;
    restarts += o.restarts;
    stiff_steps += o.stiff_steps;
    recomputed_steps += o.recomputed_steps;
    return *this;
  }
};

// Every counter of SolverStats by name, for bindings and reports: f(name, value).
template <class F>
void forEachStat(const SolverStats& s, F&& f) {
  f("steps", s.steps);
  f("rhs_evals", s.rhs_evals);
  f("jac_evals", s.jac_evals);
  f("lin_setups", s.lin_setups);
  f("err_test_fails", s.err_test_fails);
  f("nonlin_iters", s.nonlin_iters);
  f("nonlin_conv_fails", s.nonlin_conv_fails);
  f("restarts", s.restarts);
  f("stiff_steps", s.stiff_steps);
  f("recomputed_steps", s.recomputed_steps);
}

// A method whose back end this build does not have: bdf and adams are CVODES', compiled
// in where the program links crane3d::cvodes (which defines CRANE3D_HAS_CVODES).
class UnavailableMethodError : public std::invalid_argument {
 public:
  explicit UnavailableMethodError(Method m)
      : std::invalid_argument(std::string("method ") + methodName(m) +
                              " needs the CVODES back end, which this program was built "
                              "without (link crane3d::cvodes, or use dop853 or dopri5)"),
        method_(m) {}
  Method method() const noexcept { return method_; }

 private:
  Method method_;
};

class SolverError : public std::runtime_error {
 public:
  SolverError(int flag, std::string flag_name, double t, std::string solver_message)
      : std::runtime_error(flag_name + " at t = " + fmt(t) +
                           (solver_message.empty() ? "" : ": " + solver_message)),
        flag_(flag),
        flag_name_(std::move(flag_name)),
        t_(t),
        solver_message_(std::move(solver_message)) {}
  int flag() const noexcept { return flag_; }
  const std::string& flagName() const noexcept { return flag_name_; }
  double time() const noexcept { return t_; }  // time reached when the solver stopped
  const std::string& solverMessage() const noexcept { return solver_message_; }

 protected:
  static std::string fmt(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
  }

 private:
  int flag_;
  std::string flag_name_;
  double t_;
  std::string solver_message_;
};

// The state left the model's domain at time() (the last time the solver tried).
class IntegrationDomainError : public SolverError {
 public:
  IntegrationDomainError(int flag, std::string flag_name, double t, const DomainStatus& st)
      : SolverError(flag, std::move(flag_name), t,
                    "state left the model's domain: " + st.message()),
        status_(st) {}
  const DomainStatus& status() const noexcept { return status_; }

 private:
  DomainStatus status_;
};

// A request whose fixed part (interval starts, outputs) exceeds SolverOptions::memory_limit.
class MemoryLimitError : public std::bad_alloc {
 public:
  explicit MemoryLimitError(std::string msg) : msg_(std::move(msg)) {}
  const char* what() const noexcept override { return msg_.c_str(); }

 private:
  std::string msg_;
};

namespace detail {
inline std::string formatBytes(double b) {
  char buf[48];
  if (b >= 1048576.0) {
    std::snprintf(buf, sizeof buf, "%.1f MB", b / 1048576.0);
  } else if (b >= 1024.0) {
    std::snprintf(buf, sizeof buf, "%.1f KB", b / 1024.0);
  } else {
    std::snprintf(buf, sizeof buf, "%.0f bytes", b);
  }
  return buf;
}

inline void checkMemory(double bytes, const SolverOptions& o, const char* what) {
  if (bytes > o.memory_limit)
    throw MemoryLimitError(std::string(what) + " need at least " + formatBytes(bytes) +
                           ", more than memory_limit = " + formatBytes(o.memory_limit));
}
}  // namespace detail

// The results, on a model's sizes (TrajectoryOf<M> etc.; the plain names are the crane's).
template <int NX>
struct BasicTrajectory {
  Eigen::VectorXd t;       // the grid t_0..t_N
  RowsOf<NX> x;            // x(t_k), (N + 1) x nx
  Eigen::VectorXd t_eval;  // the extra output times, as given
  RowsOf<NX> x_eval;       // x at t_eval (dense output)
  SolverStats stats;
};

template <int NX>
struct BasicCostResult {
  double J = 0.0;
  RowsOf<NX> x;  // x(t_k), (N + 1) x nx
  SolverStats stats;
};

template <int NX, int NU, int NP>
struct BasicCostGradient {
  using State = Eigen::Matrix<double, NX, 1>;
  using ParamVector = Eigen::Matrix<double, NP, 1>;
  double J = 0.0;
  RowsOf<NU> dJ_dU;                         // N x nu
  State dJ_dx0 = State::Zero();             // nx
  ParamVector dJ_dp = ParamVector::Zero();  // the model's paramNames()
  RowsOf<NX> x;                             // x(t_k), (N + 1) x nx
  SolverStats forward, backward;
};

using Trajectory = BasicTrajectory<kNx>;
using CostResult = BasicCostResult<kNx>;
using CostGradient = BasicCostGradient<kNx, kNu, kNp>;
template <class M>
using TrajectoryOf = BasicTrajectory<M::nx>;
template <class M>
using CostResultOf = BasicCostResult<M::nx>;
template <class M>
using CostGradientOf = BasicCostGradient<M::nx, M::nu, M::np>;

// What step() differentiates: nothing, (x, u), or (x, u, p).
enum class StepSensitivity { none, state_control, all };

// x+ = Phi(x, u, dt): one interval of length dt with u held, and on request its
// derivatives dx+/dx, dx+/du (and dx+/dp): for MPC, extended Kalman filters and
// Gauss-Newton. Every back end returns this type (StepResultOf<M>; StepResult: the crane's).
template <int NX, int NU, int NP>
struct BasicStepResult {
  Eigen::Matrix<double, NX, 1> x = Eigen::Matrix<double, NX, 1>::Zero();
  Eigen::Matrix<double, NX, NX> dx_dx = Eigen::Matrix<double, NX, NX>::Zero();
  Eigen::Matrix<double, NX, NU> dx_du = Eigen::Matrix<double, NX, NU>::Zero();
  Eigen::Matrix<double, NX, NP> dx_dp = Eigen::Matrix<double, NX, NP>::Zero();
  SolverStats stats;
};
using StepResult = BasicStepResult<kNx, kNu, kNp>;
template <class M>
using StepResultOf = BasicStepResult<M::nx, M::nu, M::np>;

namespace detail {

// The rope-horizontal margin of SolverOptions (CraneModel::marginStatus; for any model
// detail::marginStatus in model/concept.hpp).
inline DomainStatus horizontalMargin(const CraneData& d, double margin) noexcept {
  return CraneModel::marginStatus(d, margin);
}

// Bytes a gradient keeps whatever the back end: the interval starts it checkpoints and
// the outputs (x, dJ/dU).
inline double baseGradientBytes(Eigen::Index N, int nx = kNx, int nu = kNu) {
  return static_cast<double>(N + 1) * (2 * nx + nu + 4) * sizeof(double);
}

// The last line of defence against silent inf: an output that overflowed (a cart position
// near DBL_MAX, a cost whose square overflows) is an error, never a result.
template <class M>
void requireFiniteOutput(const Eigen::MatrixBase<M>& m, const char* what, double t) {
  if (!m.allFinite())
    throw SolverError(-20, "NON_FINITE_OUTPUT", t,
                      std::string(what) + " overflowed (inputs or costs far too large)");
}
inline void requireFiniteOutput(double v, const char* what, double t) {
  if (!std::isfinite(v))
    throw SolverError(-20, "NON_FINITE_OUTPUT", t,
                      std::string(what) + " overflowed (inputs or costs far too large)");
}

// nx: the model's state size, the length atol_state must have.
inline void validateOptions(const SolverOptions& o, int nx = kNx) {
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0))
      throw std::invalid_argument(std::string(name) + " must be finite and > 0, got " +
                                  detail::exactNumber(v));
  };
  positive(o.rtol, "rtol");
  // Below ~5 machine epsilons no step meets a relative tolerance: the step size controller
  // shrinks h until t + h == t, and the first sign of it was a NaN state at t = 0.
  if (!(o.rtol >= 1e-15))
    throw std::invalid_argument(
        "rtol must be >= 1e-15 (a tighter relative tolerance cannot "
        "be met in double precision), got " +
        detail::exactNumber(o.rtol));
  positive(o.atol, "atol");
  if (o.atol_state) {
    if (o.atol_state->size() != nx)
      throw std::invalid_argument("atol_state has " + std::to_string(o.atol_state->size()) +
                                  " entries; the model has " + std::to_string(nx) + " states");
    for (Eigen::Index i = 0; i < nx; ++i) positive((*o.atol_state)[i], "atol_state entries");
  }
  if (o.max_steps < 1)
    throw std::invalid_argument("max_steps must be >= 1, got " + std::to_string(o.max_steps));
  if (!(o.h_init >= 0) || !std::isfinite(o.h_init))
    throw std::invalid_argument("h_init must be finite and >= 0");
  if (!(o.h_max >= 0) || !std::isfinite(o.h_max))
    throw std::invalid_argument("h_max must be finite and >= 0");
  if (!(o.restart_factor > 0 && o.restart_factor <= 1))
    throw std::invalid_argument("restart_factor must be in (0, 1], got " +
                                std::to_string(o.restart_factor));
  if (!(o.horizontal_margin >= 0 && o.horizontal_margin < 1))
    throw std::invalid_argument("horizontal_margin must be in [0, 1), got " +
                                std::to_string(o.horizontal_margin));
  if (!(o.memory_limit > 0) || std::isnan(o.memory_limit))
    throw std::invalid_argument("memory_limit must be > 0 bytes");
  if (!(o.stability_bound >= 0 && o.stability_bound <= 1))
    throw std::invalid_argument("stability_bound must be in [0, 1], got " +
                                std::to_string(o.stability_bound));
  if (o.checkpoint_steps < 0)
    throw std::invalid_argument("checkpoint_steps must be >= 0, got " +
                                std::to_string(o.checkpoint_steps));
  if (static_cast<int>(o.method) < 0 || static_cast<int>(o.method) > 3)
    throw std::invalid_argument("method must be bdf, adams, dop853 or dopri5");
#ifndef CRANE3D_HAS_CVODES
  if (!isExplicit(o.method)) throw UnavailableMethodError(o.method);
#endif
}

template <class Model>
void validateProblem(const Model& model, const StateOf<Model>& x0,
                     const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                     const Eigen::Ref<const ControlMatrixOf<Model>>& U, const SolverOptions& o) {
  const Eigen::Index N = U.rows();
  if (N < 1) throw std::invalid_argument("U must have at least one row (one control interval)");
  if (t_grid.size() != N + 1)
    throw std::invalid_argument("t_grid has " + std::to_string(t_grid.size()) + " points; U has " +
                                std::to_string(N) +
                                " rows, so t_grid needs N + 1 = " + std::to_string(N + 1));
  for (Eigen::Index k = 0; k <= N; ++k) {
    if (!std::isfinite(t_grid[k]))
      throw std::invalid_argument("t_grid[" + std::to_string(k) + "] is not finite");
    if (k > 0 && !(t_grid[k] > t_grid[k - 1]))
      throw std::invalid_argument("t_grid must be strictly increasing: t_grid[" +
                                  std::to_string(k) + "] = " + std::to_string(t_grid[k]) +
                                  " <= t_grid[" + std::to_string(k - 1) +
                                  "] = " + std::to_string(t_grid[k - 1]));
  }
  for (Eigen::Index k = 0; k < N; ++k)
    for (int j = 0; j < Model::nu; ++j)
      if (!std::isfinite(U(k, j)))
        throw std::invalid_argument("U[" + std::to_string(k) + ", " + std::to_string(j) +
                                    "] is not finite");
  validateOptions(o, Model::nx);
  typename Model::Data d;
  const ControlOf<Model> u0 = U.row(0).transpose();
  DomainStatus st = model.tryCalc(d, x0, u0);
  if (st) st = marginStatus(model, d, o.horizontal_margin);
  if (!st) throw DomainError(st);
}

inline void validateTimes(const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                          const Eigen::VectorXd& t_eval) {
  const Eigen::Index N = t_grid.size() - 1;
  for (Eigen::Index i = 0; i < t_eval.size(); ++i) {
    if (!(t_eval[i] >= t_grid[0] && t_eval[i] <= t_grid[N]))
      throw std::invalid_argument("t_eval[" + std::to_string(i) +
                                  "] = " + std::to_string(t_eval[i]) + " lies outside [t_0, t_N]");
    if (i > 0 && t_eval[i] < t_eval[i - 1])
      throw std::invalid_argument("t_eval must be non-decreasing");
  }
}

}  // namespace detail
}  // namespace crane3d
