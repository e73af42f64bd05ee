// crane3d: forward sensitivities with CVODES (BDF, Adams): the states' derivatives with
// respect to the initial state, the controls and chosen parameters, s_i' = F_x s_i +
// F_theta_i (callbacks' sensRhs), integrated with the states under one error control
// (CV_STAGGERED, CVodeSetSensErrCon). What the implicit back end offers where the
// explicit one has its forward mode: sampled-measurement residual Jacobians for
// identification and the discrete step's sensitivities for MPC and state estimators.
//
// Unlike the explicit methods' forward mode these are derivatives of the continuous
// solution to the solver's tolerance, not of the computed states: central differences of
// the computed residuals agree to about the tolerance.
#pragma once

#include <memory>
#include <vector>

#include "crane3d/identification/types.hpp"
#include "crane3d/sim/cvodes/integrator.hpp"

namespace crane3d {
namespace cvodes {
namespace detail_cv {
using namespace crane3d::detail;

// N_Vector arrays (CVODES keeps its own copies; these carry the values in and out).
struct VectorArray {
  N_Vector* v = nullptr;
  int n = 0;
  VectorArray() = default;
  VectorArray(N_Vector* a, int count) : v(a), n(count) {
    if (!v && n > 0) throw std::bad_alloc();
  }
  VectorArray(const VectorArray&) = delete;
  VectorArray& operator=(const VectorArray&) = delete;
  VectorArray(VectorArray&& o) noexcept : v(o.v), n(o.n) { o.v = nullptr; }
  VectorArray& operator=(VectorArray&& o) noexcept {
    std::swap(v, o.v);
    std::swap(n, o.n);
    return *this;
  }
  ~VectorArray() {
    if (v) N_VDestroyVectorArray(v, n);
  }
};

template <class M>
using SensMatrixOf = SensitivityMatrixOf<M>;
using SensMatrix = SensitivityMatrix;

// Integrates over the merged grid segs with sensitivities for the columns [x0 (x0c) | u
// (uc) | params]; node(segment index, x, S) is called at each piece's end with the state
// and the sensitivity matrix there. The u columns are dx/du for the control of the
// current interval; they restart from 0 at each control jump (a step has one interval).
template <class M, class Node>
SolverStats sensitivityPass(const M& model, const StateOf<M>& x0,
                            const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                            const Eigen::Ref<const ControlMatrixOf<M>>& U,
                            const std::vector<Segment>& segs, const SolverOptions& opts, int x0c,
                            int uc, const std::vector<int>& params, bool with_sens, Node&& node) {
  constexpr int nx = M::nx;
  const int np = static_cast<int>(params.size());
  const int Ns = with_sens ? x0c + uc + np : 0;
  SessionOf<M> s(model, opts);
  NVectorPtr y = makeVector<nx>(s.ctx(), opts.fixed_kernels);
  view<nx>(y.get()) = x0;
  std::unique_ptr<ForwardProblemOf<M>> p =
      s.create(t_grid[0], y.get(), nullptr, 0, U.row(0).transpose());
  void* mem = p->mem.get();
  SensMatrixOf<M> S = SensMatrixOf<M>::Zero(nx, Ns);
  if (Ns > 0) S.leftCols(x0c).setIdentity();
  VectorArray yS;
  if (Ns > 0) {
    yS = VectorArray(N_VCloneVectorArray(Ns, y.get()), Ns);
    for (int i = 0; i < Ns; ++i) view<nx>(yS.v[i]) = S.col(i);
    p->ctx.sens_x0c = x0c;
    p->ctx.sens_uc = uc;
    p->ctx.sens_np = np;
    p->ctx.sens_params = params.data();
    s.check(*p, CVodeSensInit(mem, Ns, CV_STAGGERED, &sensRhs<M>, yS.v), t_grid[0]);
    s.check(*p, CVodeSensEEtolerances(mem), t_grid[0]);
    s.check(*p, CVodeSetSensErrCon(mem, SUNTRUE), t_grid[0]);
  }
  SolverStats total;
  double h = opts.h_init;
  int k_cur = 0;
  s.prepare(*p, t_grid[0], t_grid[1], 0, h);
  for (std::size_t i = 0; i < segs.size(); ++i) {
    const Segment& sg = segs[i];
    if (sg.k != k_cur) {
      total += readStats(mem);  // counters restart with CVodeReInit
      k_cur = sg.k;
      const double t0 = t_grid[k_cur];
      s.setInterval(*p, k_cur, U.row(k_cur).transpose());
      s.check(*p, CVodeReInit(mem, t0, y.get()), t0);
      if (Ns > 0) {
        for (int c = x0c; c < x0c + uc; ++c) view<nx>(yS.v[c]).setZero();
        s.check(*p, CVodeSensReInit(mem, CV_STAGGERED, yS.v), t0);
      }
      s.prepare(*p, t0, t_grid[k_cur + 1], total.steps, h);
    }
    s.advance(*p, sg.t1, y.get(), false);
    if (Ns > 0) {
      double tret = 0;
      s.check(*p, CVodeGetSens(mem, &tret, yS.v), sg.t1);
      for (int c = 0; c < Ns; ++c) S.col(c) = view<nx>(yS.v[c]);
    }
    node(i, StateOf<M>(view<nx>(y.get())), S);
    if (sg.control_jump_after) h = s.lastStep(*p);
  }
  total += readStats(mem);
  total.restarts = static_cast<long>(U.rows());
  return total;
}

}  // namespace detail_cv

// Residuals of meas along (x0, t_grid, U) and, with jacobian, dr/dx0 and dr/dp for the
// columns asked for, by CVODES forward sensitivities.
template <class M>
ResidualResultOf<M> measurementResiduals(const M& model, const StateOf<M>& x0,
                                         const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                         const Eigen::Ref<const ControlMatrixOf<M>>& U,
                                         const MeasurementsOf<M>& meas, const SolverOptions& o,
                                         bool jacobian, const JacobianColumns& columns) {
  detail::ResidualPassOf<M> pass(model, meas, t_grid, x0, o, jacobian, columns);
  const std::vector<detail::Segment>& segs = pass.segs;
  ResidualResultOf<M>& out = pass.out;
  out.stats = detail_cv::sensitivityPass(
      model, x0, t_grid, U, segs, o, static_cast<int>(pass.x0c), 0, pass.params, jacobian,
      [&](std::size_t i, const StateOf<M>& x, const detail_cv::SensMatrixOf<M>& S) {
        pass.node(segs[i].first, segs[i].last, x, S);
      });
  out.J = 0.5 * out.r.squaredNorm();
  return std::move(out);
}

// x+ = Phi(x, u, dt) with dx+/dx, dx+/du (and dx+/dp) by forward sensitivities.
template <class M>
StepResultOf<M> step(const M& model, const StateOf<M>& x, const ControlOf<M>& u, double dt,
                     const SolverOptions& o, StepSensitivity which) {
  constexpr int nx = M::nx, nu = M::nu, np = M::np;
  Eigen::VectorXd t(2);
  t << 0.0, dt;
  const ControlMatrixOf<M> U = u.transpose();
  detail::Segment one{0.0, dt, 0, 0, 0, true};
  std::vector<int> params;
  if (which == StepSensitivity::all)
    for (int i = 0; i < np; ++i) params.push_back(i);
  const bool sens = which != StepSensitivity::none;
  StepResultOf<M> r;
  r.stats = detail_cv::sensitivityPass(
      model, x, t, U, {one}, o, nx, nu, params, sens,
      [&](std::size_t, const StateOf<M>& xe, const detail_cv::SensMatrixOf<M>& S) {
        r.x = xe;
        if (!sens) return;
        r.dx_dx = S.leftCols(nx);
        r.dx_du = S.middleCols(nx, nu);
        if (which == StepSensitivity::all) r.dx_dp = S.rightCols(np);
      });
  return r;
}

}  // namespace cvodes
}  // namespace crane3d
