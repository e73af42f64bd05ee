// crane3d: CVODES integration of x' = F(x, u) under piecewise-constant controls, the
// Bolza cost J and its gradient by the CVODES adjoint.
//
// Controls are U_k on [t_k, t_{k+1}), k = 0..N-1. F jumps at every t_k, so each interval
// is integrated on its own (the CVODES guide's advice for discontinuous right-hand sides),
// with the stop time at t_{k+1}; optionally (carry_step) the last step size is carried
// into the next interval.
//
// Gradient: with lambda' = -F_x^T lambda - g_x^T, lambda(T) = phi_x^T (backward in time),
//   dJ/dU_k = int_{t_k}^{t_{k+1}} (F_u^T lambda + g_u^T) dt,
//   dJ/dp   = int_{t_0}^{T} F_p^T lambda dt,   dJ/dx0 = lambda(t_0).
// Each interval has its own forward problem with its own checkpoint tape (one tape across
// the breakpoints would need CVodeReInit inside it, which checkpoints do not record), and
// the backward problems run from the last interval to the first, lambda handed on.
//
// Errors: SolverError carries the CVODES flag name, the solver's message and the time
// reached; a state leaving the model's domain raises IntegrationDomainError (a
// SolverError) with the DomainStatus. Nothing is printed. Every SUNDIALS object is owned
// by RAII handles, so no path, exceptions included, leaks.
#pragma once

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "crane3d/cost.hpp"
#include "crane3d/model.hpp"
#include "crane3d/sundials_fixed.hpp"

namespace crane3d {

enum class Method : int { bdf = 0, adams = 1 };

struct SolverOptions {
  Method method = Method::bdf;      // BDF (stiff) or Adams-Moulton; both Newton + dense LU
  double rtol = 1e-8;               // relative tolerance
  double atol = 1e-10;              // absolute tolerance, all states
  std::optional<State> atol_state;  // per-state absolute tolerance (overrides atol)
  long max_steps = 1000000;         // limit on steps of one pass, all intervals together
  // Start each interval with the previous interval's last step size instead of the
  // solver's estimate. Measured on `transfer` it does not pay: after a control jump the
  // restart is limited by the order ramp-up through the velocity transient, not by the
  // first step (10,134 steps carried vs 10,037 not), so it is off by default.
  bool carry_step = false;
  double h_init = 0.0;         // first step on interval 0 (0: the solver's estimate)
  double h_max = 0.0;          // largest step (0: unlimited)
  long checkpoint_steps = 0;   // adjoint: steps between checkpoints; 0: adaptive
  bool param_gradient = true;  // compute dJ/dp (costs one dF/dp per quadrature eval)
  // Fixed-size vector kernels and LU (sundials_fixed.hpp) instead of SUNDIALS' generic
  // serial ones: same arithmetic, a fraction of the overhead. Off only for comparison.
  bool fixed_kernels = true;
};

struct SolverStats {
  long steps = 0;
  long rhs_evals = 0;
  long jac_evals = 0;
  long lin_setups = 0;
  long err_test_fails = 0;
  long nonlin_iters = 0;
  long nonlin_conv_fails = 0;
  long restarts = 0;  // intervals started (N per pass)

  SolverStats& operator+=(const SolverStats& o) {
    steps += o.steps;
    rhs_evals += o.rhs_evals;
    jac_evals += o.jac_evals;
    lin_setups += o.lin_setups;
    err_test_fails += o.err_test_fails;
    nonlin_iters += o.nonlin_iters;
    nonlin_conv_fails += o.nonlin_conv_fails;
    restarts += o.restarts;
    return *this;
  }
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

struct Trajectory {
  Eigen::VectorXd t;       // the grid t_0..t_N
  RowMatrixX8 x;           // x(t_k), (N + 1) x 8
  Eigen::VectorXd t_eval;  // the extra output times, as given
  RowMatrixX8 x_eval;      // x at t_eval (dense output)
  SolverStats stats;
};

struct CostResult {
  double J = 0.0;
  RowMatrixX8 x;  // x(t_k), (N + 1) x 8
  SolverStats stats;
};

struct CostGradient {
  double J = 0.0;
  RowMatrixX2 dJ_dU;                                                            // N x 2
  State dJ_dx0 = State::Zero();                                                 // 8
  Eigen::Matrix<double, kNp, 1> dJ_dp = Eigen::Matrix<double, kNp, 1>::Zero();  // paramNames()
  RowMatrixX8 x;  // x(t_k), (N + 1) x 8
  SolverStats forward, backward;
};

namespace detail {

// ---- RAII for the SUNDIALS C objects ----------------------------------------------
struct ContextDeleter {
  void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
struct NVectorDeleter {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct MatrixDeleter {
  void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct LinSolDeleter {
  void operator()(SUNLinearSolver s) const { SUNLinSolFree(s); }
};
struct CvodeDeleter {
  void operator()(void* m) const { CVodeFree(&m); }
};
using ContextPtr = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter>;
using NVectorPtr = std::unique_ptr<std::remove_pointer_t<N_Vector>, NVectorDeleter>;
using MatrixPtr = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter>;
using LinSolPtr = std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinSolDeleter>;
using CvodePtr = std::unique_ptr<void, CvodeDeleter>;

inline ContextPtr makeContext() {
  SUNContext ctx = nullptr;
  if (SUNContext_Create(nullptr, &ctx) != 0 || !ctx)
    throw SolverError(-1, "SUNContext_Create", 0.0, "could not create a SUNDIALS context");
  return ContextPtr(ctx);
}

template <int N>
NVectorPtr makeVector(SUNContext ctx, bool fixed) {
  N_Vector v = fixed ? newFixedVector<N>(ctx) : N_VNew_Serial(N, ctx);
  if (!v) throw std::bad_alloc();
  return NVectorPtr(v);
}

inline MatrixPtr makeMatrix(SUNContext ctx, bool fixed) {
  SUNMatrix A = fixed ? newFixedMatrix<kNx>(ctx) : SUNDenseMatrix(kNx, kNx, ctx);
  if (!A) throw std::bad_alloc();
  return MatrixPtr(A);
}

inline LinSolPtr makeLinearSolver(N_Vector y, SUNMatrix A, SUNContext ctx, bool fixed) {
  SUNLinearSolver s = fixed ? FixedLuSolver<kNx>::create(ctx) : SUNLinSol_Dense(y, A, ctx);
  if (!s) throw std::bad_alloc();
  return LinSolPtr(s);
}

template <int Rows>
Eigen::Map<Eigen::Matrix<double, Rows, 1>> view(N_Vector v) {
  return Eigen::Map<Eigen::Matrix<double, Rows, 1>>(N_VGetArrayPointer(v));
}

inline std::string flagName(int flag) {
  char* name = CVodeGetReturnFlagName(static_cast<long>(flag));
  std::string s = name ? name : "CV_UNKNOWN";
  std::free(name);
  return s;
}

// Collects the solver's messages instead of letting SUNDIALS print them.
struct ErrorSink {
  std::string last;
  static void handler(int code, const char* module, const char* function, char* msg, void* self) {
    auto* sink = static_cast<ErrorSink*>(self);
    if (code == CV_WARNING) return;  // warnings do not stop the solver; keep the error
    // The adjoint module reports a backward failure twice: the cause, then a summary.
    const std::string m = std::string(module ? module : "") + "::" + (function ? function : "") +
                          ": " + (msg ? msg : "");
    sink->last = sink->last.empty() ? m : sink->last + "; " + m;
  }
};

// What a callback needs; one per control interval.
struct IntervalContext {
  const CraneModel* model = nullptr;
  const Cost* cost = nullptr;
  Control u = Control::Zero();
  int k = 0;
  bool param_gradient = true;
  CraneData data;
  State last_x = State::Constant(std::numeric_limits<double>::quiet_NaN());
  bool diff_valid = false;
  DomainStatus domain_failure;
  double domain_failure_t = 0.0;
  std::exception_ptr exception;

  // calc (+ calcDiff) at x unless the last call was at the same x; false if out of domain.
  bool evaluate(double t, const State& x, bool diff) {
    if (!(x == last_x)) {
      const DomainStatus st = model->tryCalc(data, x, u);
      if (!st) {
        domain_failure = st;
        domain_failure_t = t;
        last_x.setConstant(std::numeric_limits<double>::quiet_NaN());
        return false;
      }
      last_x = x;
      diff_valid = false;
    }
    if (diff && !diff_valid) {
      model->calcDiff(data, x, u);
      diff_valid = true;
    }
    return true;
  }
};

// Callbacks never let an exception cross the C frames of SUNDIALS: a domain failure is
// a recoverable error (the solver retries with a smaller step), anything else is stored
// and reported as unrecoverable.
template <class Body>
int guarded(IntervalContext& c, Body&& body) noexcept {
  try {
    return body();
  } catch (...) {
    c.exception = std::current_exception();
    return -1;
  }
}

inline int rhs(double t, N_Vector y, N_Vector ydot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (!c.evaluate(t, view<kNx>(y), false)) return 1;
    view<kNx>(ydot) = c.data.f;
    return 0;
  });
}

inline int jac(double t, N_Vector y, N_Vector, SUNMatrix J, void* ud, N_Vector, N_Vector,
               N_Vector) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (!c.evaluate(t, view<kNx>(y), true)) return 1;
    Eigen::Map<Eigen::Matrix<double, kNx, kNx>>(SUNDenseMatrix_Data(J)) = c.data.df_dx;
    return 0;
  });
}

inline int quad(double t, N_Vector y, N_Vector q, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    N_VGetArrayPointer(q)[0] = c.cost->running(t, c.k, x, c.u, nullptr, nullptr);
    return 0;
  });
}

// Backward: lambda' = -F_x^T lambda - g_x^T
inline int rhsB(double t, N_Vector y, N_Vector yB, N_Vector yBdot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    if (!c.evaluate(t, x, true)) return 1;
    State g_x;
    c.cost->running(t, c.k, x, c.u, &g_x, nullptr);
    c.model->adjointRhs(c.data, view<kNx>(yB), g_x, view<kNx>(yBdot));
    return 0;
  });
}

inline int jacB(double t, N_Vector y, N_Vector, N_Vector, SUNMatrix JB, void* ud, N_Vector,
                N_Vector, N_Vector) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (!c.evaluate(t, view<kNx>(y), true)) return 1;
    Eigen::Map<Eigen::Matrix<double, kNx, kNx>>(SUNDenseMatrix_Data(JB)) =
        -c.data.df_dx.transpose();
    return 0;
  });
}

// Backward quadratures q = [dJ/dU_k (2), dJ/dp (kNp)], integrated from t_{k+1} down to
// t_k from 0, so q' = -(integrand) gives q(t_k) = int_{t_k}^{t_{k+1}} integrand dt.
constexpr int kNq = kNu + kNp;
inline int quadB(double t, N_Vector y, N_Vector yB, N_Vector qBdot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    if (!c.evaluate(t, x, true)) return 1;
    const auto lam = view<kNx>(yB);
    Control g_u;
    c.cost->running(t, c.k, x, c.u, nullptr, &g_u);
    auto q = view<kNq>(qBdot);
    q.head<kNu>() = -c.model->controlGradientDensity(c.data, lam, g_u);
    if (c.param_gradient) {
      q.tail<kNp>() = -c.model->paramGradientDensity(c.data, x, c.u, lam);
    } else {
      q.tail<kNp>().setZero();
    }
    return 0;
  });
}

inline void validateProblem(const CraneModel& model, const State& x0,
                            const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                            const Eigen::Ref<const RowMatrixX2>& U, const SolverOptions& o) {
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
    for (int j = 0; j < kNu; ++j)
      if (!std::isfinite(U(k, j)))
        throw std::invalid_argument("U[" + std::to_string(k) + ", " + std::to_string(j) +
                                    "] is not finite");
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0))
      throw std::invalid_argument(std::string(name) + " must be finite and > 0, got " +
                                  std::to_string(v));
  };
  positive(o.rtol, "rtol");
  positive(o.atol, "atol");
  if (o.atol_state)
    for (int i = 0; i < kNx; ++i) positive((*o.atol_state)[i], "atol_state entries");
  if (o.max_steps < 1) throw std::invalid_argument("max_steps must be >= 1");
  if (!(o.h_init >= 0) || !std::isfinite(o.h_init))
    throw std::invalid_argument("h_init must be >= 0");
  if (!(o.h_max >= 0) || !std::isfinite(o.h_max)) throw std::invalid_argument("h_max must be >= 0");
  if (o.checkpoint_steps < 0) throw std::invalid_argument("checkpoint_steps must be >= 0");
  if (o.method != Method::bdf && o.method != Method::adams)
    throw std::invalid_argument("method must be bdf or adams");
  CraneData d;
  const DomainStatus st = model.tryCalc(d, x0, U.row(0).transpose());
  if (!st) throw DomainError(st);
}

inline SolverStats readStats(void* mem) {
  SolverStats s;
  CVodeGetNumSteps(mem, &s.steps);
  CVodeGetNumRhsEvals(mem, &s.rhs_evals);
  CVodeGetNumJacEvals(mem, &s.jac_evals);
  CVodeGetNumLinSolvSetups(mem, &s.lin_setups);
  CVodeGetNumErrTestFails(mem, &s.err_test_fails);
  CVodeGetNumNonlinSolvIters(mem, &s.nonlin_iters);
  CVodeGetNumNonlinSolvConvFails(mem, &s.nonlin_conv_fails);
  return s;
}

// One forward CVODES problem with its linear solver, error sink and callback context.
struct ForwardProblem {
  IntervalContext ctx;
  ErrorSink sink;
  NVectorPtr atol;
  MatrixPtr A;
  LinSolPtr LS;
  NVectorPtr q;
  // backward objects, used by costGradient only; must outlive `mem`
  MatrixPtr AB;
  LinSolPtr LSB;
  CvodePtr mem;  // declared last: destroyed first
};

class Session {
 public:
  Session(const CraneModel& model, const SolverOptions& opts)
      : model_(model), opts_(opts), sunctx_(makeContext()) {}

  SUNContext ctx() const { return sunctx_.get(); }

  // Creates and initialises a forward problem at (t0, y0) with control U_k.
  std::unique_ptr<ForwardProblem> create(double t0, N_Vector y0, const Cost* cost, int k,
                                         const Control& u) {
    auto p = std::make_unique<ForwardProblem>();
    p->ctx.model = &model_;
    p->ctx.cost = cost;
    p->ctx.param_gradient = opts_.param_gradient;
    setInterval(*p, k, u);
    void* mem = CVodeCreate(opts_.method == Method::bdf ? CV_BDF : CV_ADAMS, ctx());
    if (!mem) throw SolverError(CV_MEM_FAIL, "CV_MEM_FAIL", t0, "CVodeCreate failed");
    p->mem.reset(mem);
    check(*p, CVodeSetErrHandlerFn(mem, &ErrorSink::handler, &p->sink), t0);
    check(*p, CVodeInit(mem, &rhs, t0, y0), t0);
    check(*p, CVodeSetUserData(mem, &p->ctx), t0);
    if (opts_.atol_state) {
      p->atol = makeVector<kNx>(ctx(), opts_.fixed_kernels);
      view<kNx>(p->atol.get()) = *opts_.atol_state;
      check(*p, CVodeSVtolerances(mem, opts_.rtol, p->atol.get()), t0);
    } else {
      check(*p, CVodeSStolerances(mem, opts_.rtol, opts_.atol), t0);
    }
    p->A = makeMatrix(ctx(), opts_.fixed_kernels);
    p->LS = makeLinearSolver(y0, p->A.get(), ctx(), opts_.fixed_kernels);
    check(*p, CVodeSetLinearSolver(mem, p->LS.get(), p->A.get()), t0);
    check(*p, CVodeSetJacFn(mem, &jac), t0);
    if (opts_.h_max > 0) check(*p, CVodeSetMaxStep(mem, opts_.h_max), t0);
    if (cost) {
      p->q = makeVector<1>(ctx(), opts_.fixed_kernels);
      N_VConst(0.0, p->q.get());
      check(*p, CVodeQuadInit(mem, &quad, p->q.get()), t0);
      check(*p, CVodeQuadSStolerances(mem, opts_.rtol, opts_.atol), t0);
      check(*p, CVodeSetQuadErrCon(mem, SUNTRUE), t0);
    }
    return p;
  }

  void setInterval(ForwardProblem& p, int k, const Control& u) {
    p.ctx.k = k;
    p.ctx.u = u;
    p.ctx.last_x.setConstant(std::numeric_limits<double>::quiet_NaN());  // u changed
  }

  // Before integrating [t0, t1): stop time, step budget, first step.
  void prepare(ForwardProblem& p, double t0, double t1, long steps_used, double h) {
    void* mem = p.mem.get();
    check(p, CVodeSetStopTime(mem, t1), t0);
    check(p, CVodeSetMaxNumSteps(mem, std::max(1L, opts_.max_steps - steps_used)), t0);
    // always set: CVODES keeps the last value across CVodeReInit, and 0 asks for its estimate
    check(p, CVodeSetInitStep(mem, std::min(h, t1 - t0)), t0);
  }

  // Integrates to tout (<= stop time). Throws on failure.
  void advance(ForwardProblem& p, double tout, N_Vector y, bool adjoint) {
    double t = 0;
    int ncheck = 0;
    p.ctx.domain_failure = DomainStatus{};
    p.sink.last.clear();
    const int flag = adjoint ? CVodeF(p.mem.get(), tout, y, &t, CV_NORMAL, &ncheck)
                             : CVode(p.mem.get(), tout, y, &t, CV_NORMAL);
    if (flag < 0) fail(p, flag, t);
  }

  double lastStep(ForwardProblem& p) const {
    double h = 0;
    CVodeGetCurrentStep(p.mem.get(), &h);
    return opts_.carry_step ? std::abs(h) : 0.0;  // h_init is for interval 0 only
  }

  void check(ForwardProblem& p, int flag, double t) {
    if (flag < 0) fail(p, flag, t);
  }

  [[noreturn]] void fail(ForwardProblem& p, int flag, double t) {
    if (p.ctx.exception) std::rethrow_exception(p.ctx.exception);
    double tcur = t;
    if (p.mem) CVodeGetCurrentTime(p.mem.get(), &tcur);
    const std::string name = flagName(flag);
    const bool rhs_failure =
        flag == CV_RHSFUNC_FAIL || flag == CV_FIRST_RHSFUNC_ERR || flag == CV_REPTD_RHSFUNC_ERR ||
        flag == CV_UNREC_RHSFUNC_ERR || flag == CV_LSETUP_FAIL || flag == CV_CONV_FAILURE ||
        flag == CV_FWD_FAIL || flag == CV_REIFWD_FAIL || flag == CV_ERR_FAILURE;
    if (rhs_failure && !p.ctx.domain_failure.ok())
      throw IntegrationDomainError(flag, name, p.ctx.domain_failure_t, p.ctx.domain_failure);
    throw SolverError(flag, name, tcur, p.sink.last);
  }

 private:
  const CraneModel& model_;
  const SolverOptions& opts_;
  ContextPtr sunctx_;
};

// Forward pass over the grid with one reused problem, reinitialised at each breakpoint.
// Fills x at the grid, optional dense output, and J if a cost is given.
inline SolverStats forwardPass(const CraneModel& model, const State& x0,
                               const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                               const Eigen::Ref<const RowMatrixX2>& U, const SolverOptions& opts,
                               const Cost* cost, const Eigen::VectorXd* t_eval, RowMatrixX8& x,
                               RowMatrixX8* x_eval, double* J) {
  const int N = static_cast<int>(U.rows());
  Session s(model, opts);
  NVectorPtr y = makeVector<kNx>(s.ctx(), opts.fixed_kernels);
  view<kNx>(y.get()) = x0;
  x.resize(N + 1, kNx);
  x.row(0) = x0.transpose();
  std::unique_ptr<ForwardProblem> p = s.create(t_grid[0], y.get(), cost, 0, U.row(0).transpose());
  SolverStats total;
  double h = opts.h_init, Jrun = 0;
  Eigen::Index next_eval = 0;
  NVectorPtr ye;  // dense output, allocated once
  for (int k = 0; k < N; ++k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    if (k > 0) {
      total += readStats(p->mem.get());  // counters restart with CVodeReInit
      s.setInterval(*p, k, U.row(k).transpose());
      s.check(*p, CVodeReInit(p->mem.get(), t0, y.get()), t0);
      if (cost) {
        N_VConst(0.0, p->q.get());
        s.check(*p, CVodeQuadReInit(p->mem.get(), p->q.get()), t0);
      }
    }
    s.prepare(*p, t0, t1, total.steps, h);
    if (t_eval && x_eval) {
      if (!ye) ye = makeVector<kNx>(s.ctx(), opts.fixed_kernels);
      for (; next_eval < t_eval->size() && (*t_eval)[next_eval] < t1; ++next_eval) {
        const double te = (*t_eval)[next_eval];
        if (te <= t0) {
          x_eval->row(next_eval) = view<kNx>(y.get()).transpose();
          continue;
        }
        s.advance(*p, te, ye.get(), false);
        x_eval->row(next_eval) = view<kNx>(ye.get()).transpose();
      }
    }
    s.advance(*p, t1, y.get(), false);
    x.row(k + 1) = view<kNx>(y.get()).transpose();
    if (cost) {
      double tq = 0;
      s.check(*p, CVodeGetQuad(p->mem.get(), &tq, p->q.get()), t1);
      Jrun += N_VGetArrayPointer(p->q.get())[0];
    }
    h = s.lastStep(*p);
  }
  total += readStats(p->mem.get());
  total.restarts = N;
  if (t_eval && x_eval)
    for (; next_eval < t_eval->size(); ++next_eval) x_eval->row(next_eval) = x.row(N);
  if (cost) *J = Jrun + cost->terminal(x.row(N).transpose(), nullptr);
  return total;
}

}  // namespace detail

// ---------------------------------------------------------------------------------------
// Integrates x' = F(x, u) from x0 over t_grid (N + 1 points) with U (N x 2) piecewise
// constant; t_eval (non-decreasing, within [t_0, t_N]) adds dense output.
// Throws std::invalid_argument (bad grid, controls, options), DomainError (x0),
// IntegrationDomainError, SolverError.
inline Trajectory simulate(const CraneModel& model, const State& x0,
                           const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                           const Eigen::Ref<const RowMatrixX2>& U,
                           const SolverOptions& opts = SolverOptions(),
                           const Eigen::VectorXd& t_eval = Eigen::VectorXd()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  const Eigen::Index N = U.rows();
  for (Eigen::Index i = 0; i < t_eval.size(); ++i) {
    if (!(t_eval[i] >= t_grid[0] && t_eval[i] <= t_grid[N]))
      throw std::invalid_argument("t_eval[" + std::to_string(i) +
                                  "] = " + std::to_string(t_eval[i]) + " lies outside [t_0, t_N]");
    if (i > 0 && t_eval[i] < t_eval[i - 1])
      throw std::invalid_argument("t_eval must be non-decreasing");
  }
  Trajectory out;
  out.t = t_grid;
  out.t_eval = t_eval;
  out.x_eval.resize(t_eval.size(), kNx);
  out.stats = detail::forwardPass(model, x0, t_grid, U, opts, nullptr, &t_eval, out.x, &out.x_eval,
                                  nullptr);
  return out;
}

// J alone (one forward pass with the running cost as a quadrature).
inline CostResult evaluateCost(const CraneModel& model, const State& x0,
                               const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                               const Eigen::Ref<const RowMatrixX2>& U, const Cost& cost,
                               const SolverOptions& opts = SolverOptions()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  CostResult r;
  r.stats = detail::forwardPass(model, x0, t_grid, U, opts, &cost, nullptr, r.x, nullptr, &r.J);
  return r;
}

// J and dJ/dU, dJ/dx0, dJ/dp by the CVODES adjoint: one forward pass that records a
// checkpoint tape per interval, one backward pass.
inline CostGradient costGradient(const CraneModel& model, const State& x0,
                                 const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                 const Eigen::Ref<const RowMatrixX2>& U, const Cost& cost,
                                 const SolverOptions& opts = SolverOptions()) {
  using namespace detail;
  validateProblem(model, x0, t_grid, U, opts);
  const int N = static_cast<int>(U.rows());
  cost.validate(N);
  Session s(model, opts);
  CostGradient out;
  out.x.resize(N + 1, kNx);
  out.x.row(0) = x0.transpose();
  out.dJ_dU.resize(N, kNu);

  // forward, one problem and one tape per interval
  std::vector<std::unique_ptr<ForwardProblem>> probs(N);
  NVectorPtr y = makeVector<kNx>(s.ctx(), opts.fixed_kernels);
  view<kNx>(y.get()) = x0;
  double h = opts.h_init, Jrun = 0;
  long last_steps = 0;
  for (int k = 0; k < N; ++k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    probs[k] = s.create(t0, y.get(), &cost, k, U.row(k).transpose());
    ForwardProblem& p = *probs[k];
    // CVODES allocates the Hermite data of a whole checkpoint up front (two vectors per
    // step), so an interval's tape is sized from the previous interval's step count; one
    // that takes more steps just gets a second checkpoint (recomputed in the backward pass).
    const long nd = opts.checkpoint_steps > 0 ? opts.checkpoint_steps
                    : k == 0                  ? 200
                                              : std::clamp(3 * last_steps / 2 + 20, 20L, 1000L);
    s.check(p, CVodeAdjInit(p.mem.get(), nd, CV_HERMITE), t0);
    s.prepare(p, t0, t1, out.forward.steps, h);
    s.advance(p, t1, y.get(), true);
    out.x.row(k + 1) = view<kNx>(y.get()).transpose();
    double tq = 0;
    s.check(p, CVodeGetQuad(p.mem.get(), &tq, p.q.get()), t1);
    Jrun += N_VGetArrayPointer(p.q.get())[0];
    const SolverStats st = readStats(p.mem.get());
    last_steps = st.steps;
    out.forward += st;
    h = s.lastStep(p);
  }
  out.forward.restarts = N;
  State lam;
  out.J = Jrun + cost.terminal(out.x.row(N).transpose(), &lam);

  // backward, from the last interval to the first
  NVectorPtr yB = makeVector<kNx>(s.ctx(), opts.fixed_kernels);
  NVectorPtr qB = makeVector<kNq>(s.ctx(), opts.fixed_kernels);
  double hB = 0.0;  // the backward pass starts from the solver's estimate
  const int lmm = opts.method == Method::bdf ? CV_BDF : CV_ADAMS;
  for (int k = N - 1; k >= 0; --k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    ForwardProblem& p = *probs[k];
    void* mem = p.mem.get();
    int which = 0;
    view<kNx>(yB.get()) = lam;
    N_VConst(0.0, qB.get());
    s.check(p, CVodeCreateB(mem, lmm, &which), t1);
    s.check(p, CVodeInitB(mem, which, &rhsB, t1, yB.get()), t1);
    s.check(p, CVodeSetUserDataB(mem, which, &p.ctx), t1);
    if (opts.atol_state) {
      s.check(p, CVodeSVtolerancesB(mem, which, opts.rtol, p.atol.get()), t1);
    } else {
      s.check(p, CVodeSStolerancesB(mem, which, opts.rtol, opts.atol), t1);
    }
    p.AB = makeMatrix(s.ctx(), opts.fixed_kernels);
    p.LSB = makeLinearSolver(yB.get(), p.AB.get(), s.ctx(), opts.fixed_kernels);
    s.check(p, CVodeSetLinearSolverB(mem, which, p.LSB.get(), p.AB.get()), t1);
    s.check(p, CVodeSetJacFnB(mem, which, &jacB), t1);
    s.check(p, CVodeQuadInitB(mem, which, &quadB, qB.get()), t1);
    s.check(p, CVodeQuadSStolerancesB(mem, which, opts.rtol, opts.atol), t1);
    s.check(p, CVodeSetQuadErrConB(mem, which, SUNTRUE), t1);
    s.check(p, CVodeSetMaxNumStepsB(mem, which, std::max(1L, opts.max_steps - out.backward.steps)),
            t1);
    if (opts.h_max > 0) s.check(p, CVodeSetMaxStepB(mem, which, opts.h_max), t1);
    // the backward problem runs toward smaller t: its first step is negative
    if (hB > 0) s.check(p, CVodeSetInitStepB(mem, which, -std::min(hB, t1 - t0)), t1);
    p.ctx.domain_failure = DomainStatus{};
    p.ctx.last_x.setConstant(std::numeric_limits<double>::quiet_NaN());
    p.sink.last.clear();
    const int flag = CVodeB(mem, t0, CV_NORMAL);
    if (flag < 0) s.fail(p, flag, t1);
    double tret = 0;
    s.check(p, CVodeGetB(mem, which, &tret, yB.get()), t0);
    s.check(p, CVodeGetQuadB(mem, which, &tret, qB.get()), t0);
    lam = view<kNx>(yB.get());
    const auto q = view<kNq>(qB.get());
    out.dJ_dU.row(k) = q.head<kNu>().transpose();
    out.dJ_dp += q.tail<kNp>();
    void* memB = CVodeGetAdjCVodeBmem(mem, which);
    out.backward += readStats(memB);
    double hcur = 0;
    CVodeGetCurrentStep(memB, &hcur);
    hB = opts.carry_step ? std::abs(hcur) : 0.0;
    probs[k].reset();  // this interval's tape is no longer needed
  }
  out.backward.restarts = N;
  out.dJ_dx0 = lam;
  return out;
}

}  // namespace crane3d
