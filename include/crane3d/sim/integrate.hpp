// crane3d: integration of x' = F(x, u) under piecewise-constant controls U_k on
// [t_k, t_{k+1}), the Bolza cost J and its gradient dJ/dU, dJ/dx0, dJ/dp, on the back end
// that SolverOptions::method names:
//   bdf, adams      CVODES (sim/cvodes/integrator.hpp): implicit multistep with
//                   the analytic Jacobian; the robust choice, and the fast one when the
//                   friction is stiff (large fc / v_eps).
//   dop853, dopri5  explicit embedded Runge-Kutta (sim/erk/integrator.hpp) with a discrete
//                   adjoint; restarts for free at every control jump, so several times
//                   faster on the lab crane (see docs/integration.md).
// A back end provides simulate / evaluateCost / costGradient on the types of
// sim/types.hpp, templates on the model; adding one means a Method value, a backend tag
// and its case in detail::onBackend. CVODES is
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
#include <string>
#include <utility>

#include "crane3d/sim/erk/integrator.hpp"
#include "crane3d/sim/types.hpp"
#ifdef CRANE3D_HAS_CVODES
#include "crane3d/sim/cvodes/integrator.hpp"
#include "crane3d/sim/cvodes/sensitivity.hpp"
#endif

namespace crane3d {

namespace detail {
template <int NX>
void checkOutputs(const BasicTrajectory<NX>& r) {
  requireFiniteOutput(r.x, "the trajectory", r.t[r.t.size() - 1]);
  requireFiniteOutput(r.x_eval, "the dense output", r.t[r.t.size() - 1]);
}
template <int NX>
void checkOutputs(const BasicCostResult<NX>& r, double T) {
  requireFiniteOutput(r.x, "the trajectory", T);
  requireFiniteOutput(r.J, "the cost J", T);
}
template <int NX, int NU, int NP>
void checkOutputs(const BasicCostGradient<NX, NU, NP>& r, double T) {
  requireFiniteOutput(r.x, "the trajectory", T);
  requireFiniteOutput(r.J, "the cost J", T);
  requireFiniteOutput(r.dJ_dU, "the gradient dJ/dU", T);
  requireFiniteOutput(r.dJ_dx0, "the gradient dJ/dx0", T);
  requireFiniteOutput(r.dJ_dp, "the gradient dJ/dp", T);
}

// The back ends behind one interface, so that each entry point below names the call once:
// a backend tag's simulate / evaluateCost / costGradient forward to erk:: or cvodes::.
template <class Tableau>
struct ErkBackend {
  template <class... A>
  static auto simulate(A&&... a) {
    return erk::simulate<Tableau>(std::forward<A>(a)...);
  }
  template <class... A>
  static auto evaluateCost(A&&... a) {
    return erk::evaluateCost<Tableau>(std::forward<A>(a)...);
  }
  template <class... A>
  static auto costGradient(A&&... a) {
    return erk::costGradient<Tableau>(std::forward<A>(a)...);
  }
};
#ifdef CRANE3D_HAS_CVODES
struct CvodesBackend {
  template <class... A>
  static auto simulate(A&&... a) {
    return cvodes::simulate(std::forward<A>(a)...);
  }
  template <class... A>
  static auto evaluateCost(A&&... a) {
    return cvodes::evaluateCost(std::forward<A>(a)...);
  }
  template <class... A>
  static auto costGradient(A&&... a) {
    return cvodes::costGradient(std::forward<A>(a)...);
  }
};
#endif

// f(backend) for the back end of method m; without CVODES, bdf and adams are the named
// error.
template <class F>
auto onBackend(Method m, F&& f) {
  switch (m) {
    case Method::dop853:
      return f(ErkBackend<erk::Dop853Tableau>{});
    case Method::dopri5:
      return f(ErkBackend<erk::Dopri5Tableau>{});
    default:
      break;
  }
#ifdef CRANE3D_HAS_CVODES
  return f(CvodesBackend{});
#else
  throw UnavailableMethodError(m);
#endif
}
}  // namespace detail

// Integrates from x0 over t_grid (N + 1 points) with U (N x nu); t_eval (non-decreasing,
// within [t_0, t_N]) adds dense output. Model: any model of model/concept.hpp.
template <class Model>
TrajectoryOf<Model> simulate(const Model& model, const StateOf<Model>& x0,
                             const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                             const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                             const SolverOptions& opts = SolverOptions(),
                             const Eigen::VectorXd& t_eval = Eigen::VectorXd()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  detail::validateTimes(t_grid, t_eval);
  TrajectoryOf<Model> r = detail::onBackend(
      opts.method, [&](auto be) { return be.simulate(model, x0, t_grid, U, opts, t_eval); });
  detail::checkOutputs(r);
  return r;
}

// J alone: one forward pass with the running cost as a quadrature.
template <class Model>
CostResultOf<Model> evaluateCost(const Model& model, const StateOf<Model>& x0,
                                 const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                 const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                 const CostOf<Model>& cost,
                                 const SolverOptions& opts = SolverOptions()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  CostResultOf<Model> r = detail::onBackend(
      opts.method, [&](auto be) { return be.evaluateCost(model, x0, t_grid, U, cost, opts); });
  detail::checkOutputs(r, t_grid[t_grid.size() - 1]);
  return r;
}

// J and its gradient: the CVODES adjoint (bdf, adams) or the discrete adjoint of the
// Runge-Kutta scheme (dop853, dopri5).
template <class Model>
CostGradientOf<Model> costGradient(const Model& model, const StateOf<Model>& x0,
                                   const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                   const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                   const CostOf<Model>& cost,
                                   const SolverOptions& opts = SolverOptions()) {
  detail::validateProblem(model, x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  CostGradientOf<Model> r = detail::onBackend(
      opts.method, [&](auto be) { return be.costGradient(model, x0, t_grid, U, cost, opts); });
  detail::checkOutputs(r, t_grid[t_grid.size() - 1]);
  return r;
}

// x+ = Phi(x, u, dt) for repeated calls with one model, dt, options and choice of
// sensitivities (a controller's or an environment's loop; see step() for what it
// computes): dt and the options are checked once, and the explicit methods keep their
// integrator between calls. Results equal step()'s bit for bit (step() is one call of a
// Stepper). One call at a time: give each thread its own (a copy is independent). A
// moved-from Stepper may only be assigned to or destroyed. StepperOf<M> for any model;
// Stepper is the crane's.
template <class Model>
class StepperOf {
 public:
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Result = StepResultOf<Model>;

  StepperOf(const Model& model, double dt, const SolverOptions& opts = SolverOptions(),
            StepSensitivity which = StepSensitivity::none)
      : impl_(std::make_unique<Impl>(model, dt, opts, which)) {}
  StepperOf(const StepperOf& other)
      : StepperOf(other.model(), other.dt(), other.options(), other.which()) {}
  StepperOf& operator=(const StepperOf& other) {
    if (this != &other) *this = StepperOf(other);
    return *this;
  }
  StepperOf(StepperOf&&) noexcept = default;
  StepperOf& operator=(StepperOf&&) noexcept = default;

  Result operator()(const State& x, const Control& u) {
    Impl& m = *impl_;
    // validateProblem's checks of (x, u) for one interval, without its allocations
    for (int j = 0; j < Model::nu; ++j)
      if (!std::isfinite(u[j]))
        throw std::invalid_argument("U[0, " + std::to_string(j) + "] is not finite");
    DomainStatus st = m.model.tryCalc(m.d, x, u);
    if (st) st = detail::marginStatus(m.model, m.d, m.o.horizontal_margin);
    if (!st) throw DomainError(st);
    Result r;
    if (m.dop853) {
      r = (*m.dop853)(x, u, m.dt, m.which);
    } else if (m.dopri5) {
      r = (*m.dopri5)(x, u, m.dt, m.which);
    } else {
#ifdef CRANE3D_HAS_CVODES
      r = cvodes::step(m.model, x, u, m.dt, m.o, m.which);
#endif
      // without CVODES, Impl's constructor refused bdf and adams
    }
    detail::requireFiniteOutput(r.x, "x+", m.dt);
    detail::requireFiniteOutput(r.dx_dx, "dx+/dx", m.dt);
    detail::requireFiniteOutput(r.dx_du, "dx+/du", m.dt);
    detail::requireFiniteOutput(r.dx_dp, "dx+/dp", m.dt);
    return r;
  }

  const Model& model() const noexcept {
    return impl_->model;
  }
  double dt() const noexcept {
    return impl_->dt;
  }
  const SolverOptions& options() const noexcept {
    return impl_->o;
  }
  StepSensitivity which() const noexcept {
    return impl_->which;
  }

 private:
  // On the heap, so that a Stepper moves without moving what its integrator refers to.
  struct Impl {
    Impl(const Model& m, double step, const SolverOptions& opts, StepSensitivity w)
        : model(m), dt(step), o(opts), which(w) {
      if (!(std::isfinite(dt) && dt > 0))
        throw std::invalid_argument("dt must be finite and > 0, got " + std::to_string(dt));
      detail::validateOptions(o, Model::nx);
      if (o.method == Method::dop853)
        dop853 = std::make_unique<erk::StepWorkspace<erk::Dop853Tableau, Model>>(model, o);
      if (o.method == Method::dopri5)
        dopri5 = std::make_unique<erk::StepWorkspace<erk::Dopri5Tableau, Model>>(model, o);
#ifndef CRANE3D_HAS_CVODES
      if (!isExplicit(o.method)) throw UnavailableMethodError(o.method);
#endif
    }
    Model model;
    double dt;
    SolverOptions o;
    StepSensitivity which;
    typename Model::Data d;  // the check's evaluation
    std::unique_ptr<erk::StepWorkspace<erk::Dop853Tableau, Model>> dop853;
    std::unique_ptr<erk::StepWorkspace<erk::Dopri5Tableau, Model>> dopri5;
  };
  std::unique_ptr<Impl> impl_;
};
using Stepper = StepperOf<CraneModel>;

// x+ = Phi(x, u, dt) with u held over dt, and on request dx+/dx, dx+/du (and dx+/dp):
// the discrete-time model of MPC and state estimators. The sensitivities are the forward
// mode of the explicit methods (exact for the computed x+) or, with bdf and adams, CVODES
// forward sensitivities under the same error control as x+ (to the tolerance). For many
// calls with the same dt and options, a Stepper does the same with less overhead.
template <class Model>
StepResultOf<Model> step(const Model& model, const StateOf<Model>& x, const ControlOf<Model>& u,
                         double dt, const SolverOptions& opts = SolverOptions(),
                         StepSensitivity which = StepSensitivity::none) {
  return StepperOf<Model>(model, dt, opts, which)(x, u);
}

}  // namespace crane3d
