// crane3d: the discrete step x+ = Phi(x, u, dt) by a fixed-step Runge-Kutta method, for
// control rates: the classic RK4, and the implicit Gauss-Legendre (order 2s) and Radau IIA
// (order 2s - 1, L-stable) methods with s = 1..3 stages, each taking `steps` equal
// sub-steps of h = dt / steps. No error control: the cost of a step is fixed, and an
// A-stable method takes the stiffness of the smoothed Coulomb friction at any h (an
// explicit method's step is capped near 4 ms there).
//
// Stages: K_i = F(x + h sum_j a_ij K_j, u), i = 1..s; x+ = x + h sum_i b_i K_i. The
// implicit stage equations R(K) = K - F(Y(K)) = 0 are solved by Newton's method on the
// analytic Jacobian, M dK = -R with the block matrix M_ij = delta_ij I - h a_ij F_x(Y_i),
// from K_i = F(x), until max |h R_i| <= newton_tol (1 + max |x|), re-evaluating F_x at
// every iterate (full Newton: at most a few iterations at control rates). An iteration
// count reached without convergence is a named SolverError (FIXED_NEWTON_FAIL) with the
// residual reached, never a silent x+.
//
// Sensitivities, by the implicit function theorem on the converged stages (not by
// differences): with S = d(x_n)/d(theta) for theta = (x, u[, p]),
//   M dK = J S + [0 | F_u | F_p] (stacked over the stages, J_i = F_x(Y_i)),
//   S <- S + h sum_i b_i dK_i,
// the exact derivative of the stage equations' solution: of the computed x+ up to the
// Newton residual. RK4 is the same with a strictly lower A (its M is block triangular, so
// its sensitivities are those of the computed x+ exactly).
//
// On any model of model/concept.hpp. Errors: std::invalid_argument for bad options or dt,
// DomainError for an (x, u) outside the domain, IntegrationDomainError when a stage state
// leaves it, SolverError for Newton's failure. Nothing is printed; no heap in a step (the
// Newton matrices are fixed-size for each stage count).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "crane3d/model/concept.hpp"
#include "crane3d/sim/types.hpp"

namespace crane3d {

enum class FixedScheme { rk4, gauss_legendre, radau_iia };

inline const char* fixedSchemeName(FixedScheme s) noexcept {
  switch (s) {
    case FixedScheme::rk4:
      return "rk4";
    case FixedScheme::gauss_legendre:
      return "gauss_legendre";
    case FixedScheme::radau_iia:
      return "radau_iia";
  }
  return "?";
}

struct FixedStepOptions {
  FixedScheme scheme = FixedScheme::radau_iia;
  int stages = 2;  // 1..3 for gauss_legendre and radau_iia; rk4 has 4 (the value is ignored)
  int steps = 1;   // equal sub-steps per dt, 1..1000
  int newton_iterations = 10;  // the most Newton solves per sub-step, 1..100
  double newton_tol = 1e-12;   // on max |h R_i| / (1 + max |x|)
  double horizontal_margin = SolverOptions().horizontal_margin;  // as SolverOptions'
};

// A Butcher tableau of at most 4 stages.
struct FixedTableau {
  int s = 0;
  int order = 0;
  bool is_implicit = false;
  double a[4][4] = {};
  double b[4] = {};
  double c[4] = {};
};

// The tableau of (scheme, stages); std::invalid_argument outside the range.
inline FixedTableau fixedTableau(FixedScheme scheme, int stages) {
  FixedTableau t;
  if (scheme == FixedScheme::rk4) {
    t.s = 4;
    t.order = 4;
    t.a[1][0] = 0.5;
    t.a[2][1] = 0.5;
    t.a[3][2] = 1.0;
    const double b[4] = {1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6};
    const double c[4] = {0.0, 0.5, 0.5, 1.0};
    for (int i = 0; i < 4; ++i) {
      t.b[i] = b[i];
      t.c[i] = c[i];
    }
    return t;
  }
  if (stages < 1 || stages > 3)
    throw std::invalid_argument(std::string("FixedStepOptions: stages = ") +
                                std::to_string(stages) + " is outside [1, 3] for " +
                                fixedSchemeName(scheme));
  t.s = stages;
  t.is_implicit = true;
  if (scheme == FixedScheme::gauss_legendre) {
    t.order = 2 * stages;
    if (stages == 1) {  // the implicit midpoint rule
      t.a[0][0] = 0.5;
      t.b[0] = 1.0;
      t.c[0] = 0.5;
    } else if (stages == 2) {
      const double r = std::sqrt(3.0) / 6;
      t.a[0][0] = 0.25;
      t.a[0][1] = 0.25 - r;
      t.a[1][0] = 0.25 + r;
      t.a[1][1] = 0.25;
      t.b[0] = t.b[1] = 0.5;
      t.c[0] = 0.5 - r;
      t.c[1] = 0.5 + r;
    } else {
      const double r = std::sqrt(15.0);
      t.a[0][0] = 5.0 / 36;
      t.a[0][1] = 2.0 / 9 - r / 15;
      t.a[0][2] = 5.0 / 36 - r / 30;
      t.a[1][0] = 5.0 / 36 + r / 24;
      t.a[1][1] = 2.0 / 9;
      t.a[1][2] = 5.0 / 36 - r / 24;
      t.a[2][0] = 5.0 / 36 + r / 30;
      t.a[2][1] = 2.0 / 9 + r / 15;
      t.a[2][2] = 5.0 / 36;
      t.b[0] = t.b[2] = 5.0 / 18;
      t.b[1] = 4.0 / 9;
      t.c[0] = 0.5 - r / 10;
      t.c[1] = 0.5;
      t.c[2] = 0.5 + r / 10;
    }
  } else {
    t.order = 2 * stages - 1;
    if (stages == 1) {  // implicit Euler
      t.a[0][0] = 1.0;
      t.b[0] = 1.0;
      t.c[0] = 1.0;
    } else if (stages == 2) {
      t.a[0][0] = 5.0 / 12;
      t.a[0][1] = -1.0 / 12;
      t.a[1][0] = 0.75;
      t.a[1][1] = 0.25;
      t.b[0] = 0.75;
      t.b[1] = 0.25;
      t.c[0] = 1.0 / 3;
      t.c[1] = 1.0;
    } else {
      const double r = std::sqrt(6.0);
      t.a[0][0] = (88 - 7 * r) / 360;
      t.a[0][1] = (296 - 169 * r) / 1800;
      t.a[0][2] = (-2 + 3 * r) / 225;
      t.a[1][0] = (296 + 169 * r) / 1800;
      t.a[1][1] = (88 + 7 * r) / 360;
      t.a[1][2] = (-2 - 3 * r) / 225;
      t.a[2][0] = (16 - r) / 36;
      t.a[2][1] = (16 + r) / 36;
      t.a[2][2] = 1.0 / 9;
      for (int j = 0; j < 3; ++j) t.b[j] = t.a[2][j];
      t.c[0] = (4 - r) / 10;
      t.c[1] = (4 + r) / 10;
      t.c[2] = 1.0;
    }
  }
  return t;
}

// x+ = Phi(x, u, dt) by the fixed-step method of FixedStepOptions, with dx+/dx, dx+/du (and
// dx+/dp) on request; the result type is the adaptive Stepper's. One call at a time (the
// workspace is a member); a copy is independent.
template <class Model>
class FixedStepperOf {
 public:
  static constexpr int nx = Model::nx, nu = Model::nu, np = Model::np;
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Result = StepResultOf<Model>;

  FixedStepperOf(const Model& model, double dt, const FixedStepOptions& o = FixedStepOptions(),
                 StepSensitivity which = StepSensitivity::none)
      : model_(model), dt_(dt), o_(o), which_(which), tab_(fixedTableau(o.scheme, o.stages)) {
    if (!(std::isfinite(dt) && dt > 0))
      throw std::invalid_argument("dt must be finite and > 0, got " + std::to_string(dt));
    if (o.steps < 1 || o.steps > 1000)
      throw std::invalid_argument("FixedStepOptions: steps = " + std::to_string(o.steps) +
                                  " is outside [1, 1000]");
    if (o.newton_iterations < 1 || o.newton_iterations > 100)
      throw std::invalid_argument("FixedStepOptions: newton_iterations = " +
                                  std::to_string(o.newton_iterations) + " is outside [1, 100]");
    if (!(std::isfinite(o.newton_tol) && o.newton_tol > 0))
      throw std::invalid_argument("FixedStepOptions: newton_tol must be finite and > 0, got " +
                                  std::to_string(o.newton_tol));
    if (!(o.horizontal_margin >= 0 && o.horizontal_margin < 1))
      throw std::invalid_argument("FixedStepOptions: horizontal_margin must be in [0, 1), got " +
                                  std::to_string(o.horizontal_margin));
  }

  Result operator()(const State& x, const Control& u) {
    for (int j = 0; j < nu; ++j)
      if (!std::isfinite(u[j]))
        throw std::invalid_argument("u[" + std::to_string(j) + "] is not finite");
    DomainStatus st = model_.tryCalc(d_[0], x, u);
    if (st) st = detail::marginStatus(model_, d_[0], o_.horizontal_margin);
    if (!st) throw DomainError(st);
    // the stage count as a compile-time constant: the Newton matrices are fixed-size
    switch (tab_.s) {
      case 1:
        return run<1>(x, u);
      case 2:
        return run<2>(x, u);
      case 3:
        return run<3>(x, u);
      default:
        return run<4>(x, u);
    }
  }

  const Model& model() const noexcept { return model_; }
  double dt() const noexcept { return dt_; }
  const FixedStepOptions& options() const noexcept { return o_; }
  const FixedTableau& tableau() const noexcept { return tab_; }

 private:
  static constexpr int kMaxStages = 4;
  static constexpr int kMaxCols = nx + nu + np;
  using Sens = Eigen::Matrix<double, nx, Eigen::Dynamic, 0, nx, kMaxCols>;
  template <int S>
  using Stacked = Eigen::Matrix<double, S * nx, 1>;
  template <int S>
  using Newton = Eigen::Matrix<double, S * nx, S * nx>;

  template <int S>
  Result run(const State& x, const Control& u) {
    Result r;
    const bool sens = which_ != StepSensitivity::none;
    const bool params = which_ == StepSensitivity::all;
    const int cols = nx + nu + (params ? np : 0);
    Sens Sx = Sens::Zero(nx, sens ? cols : 0);
    if (sens) Sx.leftCols(nx).setIdentity();
    const double h = dt_ / o_.steps;
    State xn = x;
    for (int n = 0; n < o_.steps; ++n) {
      const double t = n * h;
      if (tab_.is_implicit) {
        solveStages<S>(t, h, xn, u, r.stats);
      } else {
        explicitStages<S>(t, h, xn, u, r.stats);
      }
      if (sens) sensitivity<S>(h, u, params, Sx, r.stats);
      State inc = State::Zero();
      for (int i = 0; i < S; ++i) inc += tab_.b[i] * K_[i];
      xn += h * inc;
      ++r.stats.steps;
    }
    detail::requireFiniteOutput(xn, "x+", dt_);
    r.x = xn;
    if (sens) {
      r.dx_dx = Sx.leftCols(nx);
      r.dx_du = Sx.middleCols(nx, nu);
      if (params) r.dx_dp = Sx.rightCols(np);
      // as the Stepper's: a derivative that is not finite is an error, not a result
      detail::requireFiniteOutput(r.dx_dx, "dx+/dx", dt_);
      detail::requireFiniteOutput(r.dx_du, "dx+/du", dt_);
      detail::requireFiniteOutput(r.dx_dp, "dx+/dp", dt_);
    }
    return r;
  }

  // Stage states Y_i = x + h sum_j a_ij K_j and F there, behind the domain checks; the
  // residual max_i |h (K_i - F_i)| into *residual and K - F into R. A stage outside the
  // domain is reported, not thrown: the line search shortens the step instead.
  template <int S>
  DomainStatus evaluate(double h, const State& x, const Control& u, double* residual, Stacked<S>& R,
                        SolverStats& stats) {
    *residual = 0;
    for (int i = 0; i < S; ++i) {
      const DomainStatus st = stage<S>(i, S, h, x, u, stats);
      if (!st) return st;
      R.template segment<nx>(i * nx) = K_[i] - d_[i].f;
      *residual = std::max(*residual, h * R.template segment<nx>(i * nx).cwiseAbs().maxCoeff());
    }
    if (!std::isfinite(*residual)) {
      DomainStatus st;
      st.condition = DomainCondition::non_finite_result;
      st.values = {{-1.0, *residual}};
      return st;
    }
    return DomainStatus{};
  }
  template <int S>
  void jacobians(const Control& u, SolverStats& stats) {
    for (int i = 0; i < S; ++i) {
      model_.calcDiff(d_[i], Y_[i], u);
      ++stats.jac_evals;
    }
  }

  // M = I - h (a_ij F_x(Y_i)) blocks, from the Jacobians of the last evaluation.
  template <int S>
  Newton<S> newtonMatrix(double h) const {
    Newton<S> M = Newton<S>::Identity();
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j)
        if (tab_.a[i][j] != 0.0)
          M.template block<nx, nx>(i * nx, j * nx) -= (h * tab_.a[i][j]) * d_[i].df_dx;
    return M;
  }

  // Stage i: Y_i = x + h sum_{j < upto} a_ij K_j and calc there into d_[i], behind the
  // domain checks (RK4 passes upto = i: a is strictly lower).
  template <int S>
  DomainStatus stage(int i, int upto, double h, const State& x, const Control& u,
                     SolverStats& stats) {
    State y = x;
    for (int j = 0; j < upto; ++j)
      if (tab_.a[i][j] != 0.0) y += (h * tab_.a[i][j]) * K_[j];
    Y_[i] = y;
    DomainStatus st = model_.tryCalc(d_[i], y, u);
    if (st) st = detail::marginStatus(model_, d_[i], o_.horizontal_margin);
    if (st) ++stats.rhs_evals;
    return st;
  }

  // RK4: the stages in order.
  template <int S>
  void explicitStages(double t, double h, const State& x, const Control& u, SolverStats& stats) {
    for (int i = 0; i < S; ++i) {
      const DomainStatus st = stage<S>(i, i, h, x, u, stats);
      if (!st) throw IntegrationDomainError(-10, "FIXED_DOMAIN_FAIL", t + tab_.c[i] * h, st);
      K_[i] = d_[i].f;
    }
  }

  template <int S>
  void solveStages(double t, double h, const State& x, const Control& u, SolverStats& stats) {
    // the first guess: every stage's slope is F(x) (the explicit Euler predictor of the
    // stage states), or, where that leaves the domain, zero (every stage state at x)
    DomainStatus st = model_.tryCalc(d_[0], x, u);
    if (!st) throw IntegrationDomainError(-10, "FIXED_DOMAIN_FAIL", t, st);
    ++stats.rhs_evals;
    for (int i = 0; i < S; ++i) K_[i] = d_[0].f;
    const double scale = o_.newton_tol * (1.0 + x.cwiseAbs().maxCoeff());
    double residual = 0;
    Stacked<S> R;
    st = evaluate<S>(h, x, u, &residual, R, stats);
    if (!st) {
      for (int i = 0; i < S; ++i) K_[i].setZero();
      st = evaluate<S>(h, x, u, &residual, R, stats);
      if (!st) throw IntegrationDomainError(-10, "FIXED_DOMAIN_FAIL", t, st);
    }
    for (int it = 0;; ++it) {
      if (residual <= scale) {
        jacobians<S>(u, stats);  // fresh at the converged stages, for the sensitivities
        return;
      }
      if (it == o_.newton_iterations) break;
      jacobians<S>(u, stats);
      const Eigen::PartialPivLU<Newton<S>> lu(newtonMatrix<S>(h));
      ++stats.lin_setups;
      ++stats.nonlin_iters;
      const Stacked<S> dK = lu.solve(-R);
      // Backtracking on the residual: the smoothed Coulomb friction's tanh(v / v_eps) bends
      // F within 0.01 m/s, where a full Newton step from F(x) overshoots and cycles.
      const std::array<State, kMaxStages> K0 = K_;
      bool accepted = false;
      double alpha = 1.0;
      for (int ls = 0; ls < 12 && !accepted; ++ls, alpha *= 0.5) {
        for (int i = 0; i < S; ++i) K_[i] = K0[i] + alpha * dK.template segment<nx>(i * nx);
        double trial = 0;
        Stacked<S> Rt;
        if (evaluate<S>(h, x, u, &trial, Rt, stats) && trial < residual) {
          residual = trial;
          R = Rt;
          accepted = true;
        }
      }
      if (!accepted) break;
    }
    ++stats.nonlin_conv_fails;
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "%s with %d stages: Newton did not converge in %d iterations (residual "
                  "%.3g, tolerance %.3g); take more steps per dt or raise newton_iterations",
                  fixedSchemeName(o_.scheme), S, o_.newton_iterations, residual, scale);
    throw SolverError(-4, "FIXED_NEWTON_FAIL", t, buf);
  }

  // Sx <- Sx + h sum_i b_i dK_i with M dK = J Sx + [0 | F_u | F_p] at the converged stages;
  // for RK4 (M block lower triangular) by forward substitution, stage by stage.
  template <int S>
  void sensitivity(double h, const Control& u, bool params, Sens& Sx, SolverStats& stats) {
    const Eigen::Index cols = Sx.cols();
    if (!tab_.is_implicit) jacobians<S>(u, stats);
    if (params)
      for (int i = 0; i < S; ++i) model_.calcDiffParams(d_[i], Y_[i], u);
    Sens inc = Sens::Zero(nx, cols);
    if (!tab_.is_implicit) {
      std::array<Sens, kMaxStages> dK;
      for (int i = 0; i < S; ++i) {
        Sens dY = Sx;
        for (int j = 0; j < i; ++j)
          if (tab_.a[i][j] != 0.0) dY += (h * tab_.a[i][j]) * dK[j];
        dK[i].noalias() = d_[i].df_dx * dY;
        addForcing(i, params, dK[i]);
        inc += tab_.b[i] * dK[i];
      }
    } else if (params) {
      implicitSensitivity<S, kMaxCols>(h, Sx, inc);
    } else {
      implicitSensitivity<S, nx + nu>(h, Sx, inc);
    }
    Sx += h * inc;
  }

  // The implicit methods' M dK = J Sx + forcing with C columns at compile time (the solve
  // of fixed-size blocks; with a dynamic column count GCC 12 warned of unset blocks).
  template <int S, int C>
  void implicitSensitivity(double h, const Sens& Sx, Sens& inc) const {
    using Rhs = Eigen::Matrix<double, S * nx, C>;
    const Eigen::Matrix<double, nx, C> Sc = Sx;
    Rhs rhs;
    for (int i = 0; i < S; ++i) {
      auto blk = rhs.template middleRows<nx>(i * nx);
      blk.noalias() = d_[i].df_dx * Sc;
      addForcing(i, C == kMaxCols, blk);
    }
    const Rhs dK = Eigen::PartialPivLU<Newton<S>>(newtonMatrix<S>(h)).solve(rhs);
    for (int i = 0; i < S; ++i) inc += tab_.b[i] * dK.template middleRows<nx>(i * nx);
  }

  // dF/du (and, with params, dF/dp) of stage i into its columns of a sensitivity block;
  // a block of nx + nu columns at compile time has no parameter columns.
  template <class Blk>
  void addForcing(int i, bool params, Blk&& blk) const {
    blk.middleCols(nx, nu) += d_[i].df_du;
    constexpr int cols = std::decay_t<Blk>::ColsAtCompileTime;
    if constexpr (cols == Eigen::Dynamic || cols == kMaxCols) {
      if (params) blk.rightCols(np) += d_[i].df_dp;
    } else {
      (void)params;
    }
  }

  Model model_;
  double dt_;
  FixedStepOptions o_;
  StepSensitivity which_;
  FixedTableau tab_;
  std::array<typename Model::Data, kMaxStages> d_;
  std::array<State, kMaxStages> K_, Y_;
};
using FixedStepper = FixedStepperOf<CraneModel>;

}  // namespace crane3d
