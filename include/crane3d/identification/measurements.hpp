// crane3d: least squares on sampled measurements, for identifying the model from a logged
// run, on every back end: residuals r_kj = w_j (h_j(x(t_k)) - y_kj) at the measurement
// times (identification/types.hpp), their Jacobian dr/dx0, dr/dp (the explicit
// scheme's forward mode, identification/erk.hpp, or CVODES forward
// sensitivities, sim/cvodes/sensitivity.hpp) and the gradient of J = 1/2 |r|^2 by
// the explicit scheme's discrete adjoint. Like integrate.hpp, its bdf / adams path is there
// where CRANE3D_HAS_CVODES is defined (crane3d::cvodes). Each is a template on the model
// (model/concept.hpp); a model's log holds the outputs of MeasuredOutputs<M>.
#pragma once

#include <string>

#include "crane3d/identification/erk.hpp"
#include "crane3d/identification/types.hpp"
#ifdef CRANE3D_HAS_CVODES
#include "crane3d/sim/cvodes/sensitivity.hpp"
#endif

namespace crane3d {

namespace detail {
template <int NX>
BasicResidualResult<NX> checkedMeasurementResult(BasicResidualResult<NX> r, double T) {
  requireFiniteOutput(r.J, "the measurement cost J", T);
  requireFiniteOutput(r.r, "the residuals", T);
  requireFiniteOutput(r.dr_dx0, "dr/dx0", T);
  requireFiniteOutput(r.dr_dp, "dr/dp", T);
  return r;
}
template <int NX, int NU, int NP>
BasicCostGradient<NX, NU, NP> checkedMeasurementResult(BasicCostGradient<NX, NU, NP> r, double T) {
  requireFiniteOutput(r.J, "the measurement cost J", T);
  requireFiniteOutput(r.dJ_dU, "the gradient dJ/dU", T);
  requireFiniteOutput(r.dJ_dx0, "the gradient dJ/dx0", T);
  requireFiniteOutput(r.dJ_dp, "the gradient dJ/dp", T);
  return r;
}
}  // namespace detail

// The residuals of meas along the run (x0, t_grid, U), with the Jacobian columns asked for
// if jacobian: the forward mode of the explicit scheme (dop853, dopri5; exact for the
// computed r) or CVODES forward sensitivities (bdf, adams; to the tolerance). Throws what
// simulate throws, and std::invalid_argument for measurements outside the horizon.
template <class Model>
ResidualResultOf<Model> measurementResiduals(const Model& model, const StateOf<Model>& x0,
                                             const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                             const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                             const MeasurementsOf<Model>& meas,
                                             const SolverOptions& opts = SolverOptions(),
                                             bool jacobian = true,
                                             const JacobianColumns& columns = JacobianColumns()) {
  detail::validateMeasurementProblem(model, x0, t_grid, U, meas, opts);
  for (int p : columns.params)
    if (p < 0 || p >= Model::np)
      throw std::invalid_argument("JacobianColumns: parameter index " + std::to_string(p) +
                                  " outside [0, " + std::to_string(Model::np) + ")");
  const double T = t_grid[t_grid.size() - 1];
  if (!isExplicit(opts.method)) {
#ifdef CRANE3D_HAS_CVODES
    return detail::checkedMeasurementResult(
        cvodes::measurementResiduals(model, x0, t_grid, U, meas, opts, jacobian, columns), T);
#else
    throw UnavailableMethodError(opts.method);
#endif
  }
  if (opts.method == Method::dopri5)
    return detail::checkedMeasurementResult(
        erk::measurementResiduals<erk::Dopri5Tableau>(model, x0, t_grid, U, meas, opts, jacobian,
                                                      columns),
        T);
  return detail::checkedMeasurementResult(erk::measurementResiduals<erk::Dop853Tableau>(
                                              model, x0, t_grid, U, meas, opts, jacobian, columns),
                                          T);
}

// J = 1/2 sum_kj r_kj^2 and its gradient by the discrete adjoint of an explicit method
// (dop853, dopri5); with bdf or adams a std::invalid_argument (the CVODES adjoint with
// jumps at the samples is not provided: measurementResiduals' Jacobian gives the gradient
// with respect to x0 and p as J_r^T r).
template <class Model>
CostGradientOf<Model> measurementCostGradient(const Model& model, const StateOf<Model>& x0,
                                              const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                              const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                              const MeasurementsOf<Model>& meas,
                                              const SolverOptions& opts = SolverOptions()) {
  detail::validateMeasurementProblem(model, x0, t_grid, U, meas, opts);
  if (!isExplicit(opts.method))
    throw std::invalid_argument(
        std::string("the measurement cost's adjoint gradient needs method dop853 or dopri5, "
                    "not ") +
        methodName(opts.method));
  const double T = t_grid[t_grid.size() - 1];
  if (opts.method == Method::dopri5)
    return detail::checkedMeasurementResult(
        erk::measurementCostGradient<erk::Dopri5Tableau>(model, x0, t_grid, U, meas, opts), T);
  return detail::checkedMeasurementResult(
      erk::measurementCostGradient<erk::Dop853Tableau>(model, x0, t_grid, U, meas, opts), T);
}

}  // namespace crane3d
