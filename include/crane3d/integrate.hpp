// crane3d: integration of x' = F(x, u) under piecewise-constant controls U_k on
// [t_k, t_{k+1}), the Bolza cost J and its gradient dJ/dU, dJ/dx0, dJ/dp, on the back end
// that SolverOptions::method names:
//   bdf, adams      CVODES (integration/cvodes_integrator.hpp): implicit multistep with
//                   the analytic Jacobian; the robust choice, and the fast one when the
//                   friction is stiff (large fc / v_eps).
//   dop853, dopri5  explicit embedded Runge-Kutta (integration/erk.hpp) with a discrete
//                   adjoint; restarts for free at every control jump, so several times
//                   faster on the lab crane (see docs/integration.md).
// A back end provides simulate / evaluateCost / costGradient on the types of
// integration/types.hpp; adding one means a Method value and a case below. CVODES is
// compiled in where CRANE3D_HAS_CVODES is defined (the crane3d::cvodes CMake target does
// it and links SUNDIALS); without it, bdf and adams throw UnavailableMethodError and
// everything else (the explicit methods, step, Stepper, and what stands on them: the
// ensembles, the EKF, the MPC, the closed loop) needs Eigen alone.
//
// Every function throws std::invalid_argument (bad grid, controls, options),
// DomainError (x0 outside the model's domain), IntegrationDomainError (the state left
// it), SolverError (the solver failed) and MemoryLimitError (a std::bad_alloc: the
// request exceeds SolverOptions::memory_limit). Nothing is printed; nothing leaks.
#pragma once

#include <memory>

#include "crane3d/integration/erk.hpp"
#include "crane3d/integration/types.hpp"
#ifdef CRANE3D_HAS_CVODES
#include "crane3d/integration/cvodes_integrator.hpp"
#include "crane3d/integration/cvodes_sensitivity.hpp"
#endif

namespace crane3d {

namespace detail {
inline void checkOutputs(const Trajectory& r) {
  requireFiniteOutput(r.x, "the trajectory", r.t[r.t.size() - 1]);
  requireFiniteOutput(r.x_eval, "the dense output", r.t[r.t.size() - 1]);
}
inline void checkOutputs(const CostResult& r, double T) {
  requireFiniteOutput(r.x, "the trajectory", T);
  requireFiniteOutput(r.J, "the cost J", T);
}
inline void checkOutputs(const CostGradient& r, double T) {
  requireFiniteOutput(r.x, "the trajectory", T);
  requireFiniteOutput(r.J, "the cost J", T);
  requireFiniteOutput(r.dJ_dU, "the gradient dJ/dU", T);
  requireFiniteOutput(r.dJ_dx0, "the gradient dJ/dx0", T);
  requireFiniteOutput(r.dJ_dp, "the gradient dJ/dp", T);
}
}  // namespace detail

// Integrates from x0 over t_grid (N + 1 points) with U (N x 2); t_eval (non-decreasing,
// within [t_0, t_N]) adds dense output.
inline Trajectory simulate(const CraneModel& model, const State& x0,
                           const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                           const Eigen::Ref<const RowMatrixX2>& U,
                           const SolverOptions& opts = SolverOptions(),
                           const Eigen::VectorXd& t_eval = Eigen::VectorXd()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  detail::validateTimes(t_grid, t_eval);
  Trajectory r;
  switch (opts.method) {
    case Method::dop853:
      r = erk::simulate<erk::Dop853Tableau>(model, x0, t_grid, U, opts, t_eval);
      break;
    case Method::dopri5:
      r = erk::simulate<erk::Dopri5Tableau>(model, x0, t_grid, U, opts, t_eval);
      break;
    default:
#ifdef CRANE3D_HAS_CVODES
      r = cvodes::simulate(model, x0, t_grid, U, opts, t_eval);
#else
      throw UnavailableMethodError(opts.method);
#endif
  }
  detail::checkOutputs(r);
  return r;
}

// J alone: one forward pass with the running cost as a quadrature.
inline CostResult evaluateCost(const CraneModel& model, const State& x0,
                               const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                               const Eigen::Ref<const RowMatrixX2>& U, const Cost& cost,
                               const SolverOptions& opts = SolverOptions()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  CostResult r;
  switch (opts.method) {
    case Method::dop853:
      r = erk::evaluateCost<erk::Dop853Tableau>(model, x0, t_grid, U, cost, opts);
      break;
    case Method::dopri5:
      r = erk::evaluateCost<erk::Dopri5Tableau>(model, x0, t_grid, U, cost, opts);
      break;
    default:
#ifdef CRANE3D_HAS_CVODES
      r = cvodes::evaluateCost(model, x0, t_grid, U, cost, opts);
#else
      throw UnavailableMethodError(opts.method);
#endif
  }
  detail::checkOutputs(r, t_grid[t_grid.size() - 1]);
  return r;
}

// J and its gradient: the CVODES adjoint (bdf, adams) or the discrete adjoint of the
// Runge-Kutta scheme (dop853, dopri5).
inline CostGradient costGradient(const CraneModel& model, const State& x0,
                                 const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                 const Eigen::Ref<const RowMatrixX2>& U, const Cost& cost,
                                 const SolverOptions& opts = SolverOptions()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  CostGradient r;
  switch (opts.method) {
    case Method::dop853:
      r = erk::costGradient<erk::Dop853Tableau>(model, x0, t_grid, U, cost, opts);
      break;
    case Method::dopri5:
      r = erk::costGradient<erk::Dopri5Tableau>(model, x0, t_grid, U, cost, opts);
      break;
    default:
#ifdef CRANE3D_HAS_CVODES
      r = cvodes::costGradient(model, x0, t_grid, U, cost, opts);
#else
      throw UnavailableMethodError(opts.method);
#endif
  }
  detail::checkOutputs(r, t_grid[t_grid.size() - 1]);
  return r;
}

namespace detail {
#ifdef CRANE3D_HAS_CVODES
inline erk::StepResult cvodesStep(const CraneModel& model, const State& x, const Control& u,
                                  double dt, const SolverOptions& o, erk::StepSensitivity which) {
  return cvodes::step(model, x, u, dt, o, which);
}
#else
// validateOptions refuses bdf and adams already in such a build: never reached
inline erk::StepResult cvodesStep(const CraneModel&, const State&, const Control&, double,
                                  const SolverOptions& o, erk::StepSensitivity) {
  throw UnavailableMethodError(o.method);
}
#endif
}  // namespace detail

// x+ = Phi(x, u, dt) for repeated calls with one model, dt, options and choice of
// sensitivities (a controller's or an environment's loop; see step() for what it
// computes): dt and the options are checked once, and the explicit methods keep their
// integrator between calls. Results equal step()'s bit for bit (step() is one call of a
// Stepper). One call at a time: give each thread its own (a copy is independent). A
// moved-from Stepper may only be assigned to or destroyed.
class Stepper {
 public:
  Stepper(const CraneModel& model, double dt, const SolverOptions& opts = SolverOptions(),
          erk::StepSensitivity which = erk::StepSensitivity::none)
      : impl_(std::make_unique<Impl>(model, dt, opts, which)) {}
  Stepper(const Stepper& other)
      : Stepper(other.model(), other.dt(), other.options(), other.which()) {}
  Stepper& operator=(const Stepper& other) {
    if (this != &other) *this = Stepper(other);
    return *this;
  }
  Stepper(Stepper&&) noexcept = default;
  Stepper& operator=(Stepper&&) noexcept = default;

  erk::StepResult operator()(const State& x, const Control& u) {
    Impl& m = *impl_;
    // validateProblem's checks of (x, u) for one interval, without its allocations
    for (int j = 0; j < kNu; ++j)
      if (!std::isfinite(u[j]))
        throw std::invalid_argument("U[0, " + std::to_string(j) + "] is not finite");
    DomainStatus st = m.model.tryCalc(m.d, x, u);
    if (st) st = detail::horizontalMargin(m.d, m.o.horizontal_margin);
    if (!st) throw DomainError(st);
    erk::StepResult r;
    if (m.dop853) {
      r = (*m.dop853)(x, u, m.dt, m.which);
    } else if (m.dopri5) {
      r = (*m.dopri5)(x, u, m.dt, m.which);
    } else {
      r = detail::cvodesStep(m.model, x, u, m.dt, m.o, m.which);
    }
    detail::requireFiniteOutput(r.x, "x+", m.dt);
    detail::requireFiniteOutput(r.dx_dx, "dx+/dx", m.dt);
    detail::requireFiniteOutput(r.dx_du, "dx+/du", m.dt);
    detail::requireFiniteOutput(r.dx_dp, "dx+/dp", m.dt);
    return r;
  }

  const CraneModel& model() const noexcept { return impl_->model; }
  double dt() const noexcept { return impl_->dt; }
  const SolverOptions& options() const noexcept { return impl_->o; }
  erk::StepSensitivity which() const noexcept { return impl_->which; }

 private:
  // On the heap, so that a Stepper moves without moving what its integrator refers to.
  struct Impl {
    Impl(const CraneModel& m, double step, const SolverOptions& opts, erk::StepSensitivity w)
        : model(m), dt(step), o(opts), which(w) {
      if (!(std::isfinite(dt) && dt > 0))
        throw std::invalid_argument("dt must be finite and > 0, got " + std::to_string(dt));
      detail::validateOptions(o);
      if (o.method == Method::dop853)
        dop853 = std::make_unique<erk::StepWorkspace<erk::Dop853Tableau>>(model, o);
      if (o.method == Method::dopri5)
        dopri5 = std::make_unique<erk::StepWorkspace<erk::Dopri5Tableau>>(model, o);
    }
    CraneModel model;
    double dt;
    SolverOptions o;
    erk::StepSensitivity which;
    CraneData d;  // the check's evaluation
    std::unique_ptr<erk::StepWorkspace<erk::Dop853Tableau>> dop853;
    std::unique_ptr<erk::StepWorkspace<erk::Dopri5Tableau>> dopri5;
  };
  std::unique_ptr<Impl> impl_;
};

// x+ = Phi(x, u, dt) with u held over dt, and on request dx+/dx, dx+/du (and dx+/dp):
// the discrete-time model of MPC and state estimators. The sensitivities are the forward
// mode of the explicit methods (exact for the computed x+) or, with bdf and adams, CVODES
// forward sensitivities under the same error control as x+ (to the tolerance). For many
// calls with the same dt and options, a Stepper does the same with less overhead.
inline erk::StepResult step(const CraneModel& model, const State& x, const Control& u, double dt,
                            const SolverOptions& opts = SolverOptions(),
                            erk::StepSensitivity which = erk::StepSensitivity::none) {
  return Stepper(model, dt, opts, which)(x, u);
}

}  // namespace crane3d
