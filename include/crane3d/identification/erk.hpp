// crane3d: sampled-measurement residuals on the explicit Runge-Kutta back end
// (sim/erk/integrator.hpp). The integration grid is t_grid merged with the measurement times,
// so every residual is a node state of the one-step scheme, and both derivatives are exact
// for the r that the forward pass computed (its accepted steps frozen):
//   - dr/dx0 and dr/dp by the forward mode of the scheme (tangentStepColumns), for
//     Gauss-Newton and standard errors;
//   - the gradient of J = 1/2 sum r^2 with respect to U, x0 and p by its discrete adjoint,
//     which jumps by (dh/dx)^T w r_k at each measurement time.
// Needs Eigen only.
#pragma once

#include <vector>

#include "crane3d/identification/types.hpp"
#include "crane3d/sim/erk/integrator.hpp"

namespace crane3d {
namespace erk {

template <class Tab, class Model>
ResidualResultOf<Model> measurementResiduals(const Model& model, const StateOf<Model>& x0,
                                             const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                             const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                             const MeasurementsOf<Model>& meas,
                                             const SolverOptions& o, bool jacobian,
                                             const JacobianColumns& columns) {
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Record = typename Integrator<Tab, Model>::StepRecord;
  // the tape holds one piece at a time
  detail::ResidualPassOf<Model> pass(model, meas, t_grid, x0, o, jacobian, columns);
  const std::vector<detail::Segment>& segs = pass.segs;

  Integrator<Tab, Model> in(model, o, nullptr);
  Integrator<Tab, Model> tan(model, o, nullptr);
  in.step_budget = o.max_steps;
  typename Integrator<Tab, Model>::Checkpoint cp;
  cp.h =
      o.h_init > 0 ? o.h_init : in.initialStep(segs[0].t0, segs[0].t1, x0, U.row(0).transpose(), 0);
  std::vector<Record> tape;
  State x = x0;
  double q = 0;
  for (const detail::Segment& sg : segs) {
    const Control u = U.row(sg.k).transpose();
    tape.clear();
    in.interval(sg.k, sg.t0, sg.t1, u, x, q, cp, jacobian ? &tape : nullptr, NoDense{},
                sg.control_jump_after);
    for (const auto& rec : tape)
      tan.tangentStepColumns(rec, u, pass.S, static_cast<int>(pass.x0c), pass.params.data(),
                             pass.np());
    pass.node(sg.first, sg.last, x, pass.S);
  }
  ResidualResultOf<Model>& out = pass.out;
  out.J = 0.5 * out.r.squaredNorm();
  out.stats = in.stats;
  out.stats.restarts = static_cast<long>(t_grid.size() - 1);
  out.stats.jac_evals = tan.stats.jac_evals;
  out.stats.rhs_evals += tan.stats.rhs_evals;
  return std::move(out);
}

// J = 1/2 |r|^2 and its gradient dJ/dU, dJ/dx0, dJ/dp (CostGradient::x holds x(t_k) on
// t_grid) by the discrete adjoint of the same pass.
template <class Tab, class Model>
CostGradientOf<Model> measurementCostGradient(const Model& model, const StateOf<Model>& x0,
                                              const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                              const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                              const MeasurementsOf<Model>& meas,
                                              const SolverOptions& o) {
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Record = typename Integrator<Tab, Model>::StepRecord;
  constexpr int nx = Model::nx, nu = Model::nu;
  const Eigen::Index K = meas.samples(), m = meas.width();
  const auto N = static_cast<int>(U.rows());
  const double fixed = detail::baseGradientBytes(N, nx, nu) +
                       static_cast<double>(K) * static_cast<double>(m + nx) * sizeof(double);
  detail::checkMemory(fixed, o, "the gradient's outputs and residuals");
  detail::ResidualPassOf<Model> pass(model, meas, t_grid, x0, o, false, JacobianColumns{false, {}});
  const std::vector<detail::Segment>& segs = pass.segs;
  const ResidualResultOf<Model>& res = pass.out;

  Integrator<Tab, Model> in(model, o, nullptr);
  in.step_budget = o.max_steps;
  typename Integrator<Tab, Model>::Checkpoint cp;
  cp.h =
      o.h_init > 0 ? o.h_init : in.initialStep(segs[0].t0, segs[0].t1, x0, U.row(0).transpose(), 0);
  std::vector<Record> tape;
  std::vector<std::size_t> seg_end(segs.size());
  const auto tape_cap = static_cast<std::size_t>((o.memory_limit - fixed) / sizeof(Record));
  CostGradientOf<Model> out;
  out.x.resize(N + 1, nx);
  out.x.row(0) = x0.transpose();
  State x = x0;
  double q = 0;
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const detail::Segment& sg = segs[i];
    in.interval(sg.k, sg.t0, sg.t1, U.row(sg.k).transpose(), x, q, cp, &tape, NoDense{},
                sg.control_jump_after);
    if (tape.size() > tape_cap)
      detail::checkMemory(fixed + static_cast<double>(tape.size()) * sizeof(Record), o,
                          "the adjoint's tape of accepted steps");
    seg_end[i] = tape.size();
    if (sg.control_jump_after) out.x.row(sg.k + 1) = x.transpose();
    pass.node(sg.first, sg.last, x, pass.S);
  }
  out.forward = in.stats;
  out.forward.restarts = N;
  out.J = 0.5 * res.r.squaredNorm();

  // backwards: lambda jumps by sum_k (dh/dx)^T w r_k where a sample is taken
  const Eigen::VectorXd& w = meas.weights();
  auto jump = [&](Eigen::Index first, Eigen::Index last, State& lam) {
    for (Eigen::Index i = first; i < last; ++i) {
      MeasuredOutputs<Model>::evaluate(model, meas.outputs(), res.x.row(i).transpose(), pass.h,
                                       &pass.H);
      lam += pass.H.transpose() * (w.array() * res.r.row(i).transpose().array()).matrix();
    }
  };
  Integrator<Tab, Model> back(model, o, nullptr);
  out.dJ_dU.setZero(N, nu);
  State lam = State::Zero();
  for (std::size_t i = segs.size(); i-- > 0;) {
    const detail::Segment& sg = segs[i];
    jump(sg.first, sg.last, lam);
    const Control u = U.row(sg.k).transpose();
    Control dU = Control::Zero();
    const std::size_t begin = i == 0 ? 0 : seg_end[i - 1];
    for (std::size_t s = seg_end[i]; s-- > begin;)
      back.adjointStep(tape[s], sg.k, u, lam, dU, out.dJ_dp, o.param_gradient);
    out.dJ_dU.row(sg.k) += dU.transpose();
  }
  jump(0, pass.at_start, lam);
  out.dJ_dx0 = lam;
  out.backward = back.stats;
  out.backward.restarts = N;
  return out;
}

}  // namespace erk

}  // namespace crane3d
