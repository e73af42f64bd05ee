// crane3d: one control sequence run on many cranes at once: the scenario set of a robust
// plan (J and dJ/dU per crane, summed or maxed by the caller) and the samples of a Monte
// Carlo study (trajectories), on any model of model/concept.hpp. The cranes are split over threads
// (batch.hpp's setting), each with its own integrator workspace.
//
// A crane whose run fails (the state leaves the model's domain, the solver gives up) does
// not end the batch: its entry records why, so an optimiser can reject the trial point and
// a study can count the failures. Invalid requests (bad grid, controls, options) throw
// std::invalid_argument as the single-crane functions do, before any work.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "crane3d/model/batch.hpp"
#include "crane3d/sim/integrate.hpp"

namespace crane3d {

// Why one crane of an ensemble has no result ("" and flag 0: it has one).
struct EnsembleFailure {
  std::string message;
  std::string flag_name;  // the SolverError's flag name, or the DomainCondition's name
  double t = std::numeric_limits<double>::quiet_NaN();  // when it failed (NaN: at x0)
  explicit operator bool() const noexcept { return !message.empty(); }
};

// The results on a model's sizes (EnsembleCostOf<M> etc.; the plain names: the crane's).
template <int NX, int NU>
struct BasicEnsembleCost {
  Eigen::VectorXd J;              // per crane; NaN where it failed
  std::vector<RowsOf<NU>> dJ_dU;  // per crane, N x nu (empty without gradients or on failure)
  RowsOf<NX> x_final;             // x(t_N) per crane (NaN rows where it failed)
  std::vector<EnsembleFailure> failures;
  long steps = 0;  // forward steps over all cranes
  int failed() const {
    int n = 0;
    for (const auto& f : failures) n += f ? 1 : 0;
    return n;
  }
};

template <int NX>
struct BasicEnsembleTrajectories {
  std::vector<BasicTrajectory<NX>> runs;  // per crane (empty x on failure)
  std::vector<EnsembleFailure> failures;
};

namespace detail {
// Runs body(i) for each crane, turning the failures a trial can have into an entry.
template <class Body>
void forCranes(std::size_t n, std::vector<EnsembleFailure>& failures, Body&& body) {
  failures.assign(n, EnsembleFailure{});
  batch::parallelFor(static_cast<std::ptrdiff_t>(n), 1, [&](std::ptrdiff_t i) {
    EnsembleFailure& f = failures[static_cast<std::size_t>(i)];
    try {
      body(static_cast<std::size_t>(i));
    } catch (const SolverError& e) {  // includes IntegrationDomainError
      f.message = e.what();
      f.flag_name = e.flagName();
      f.t = e.time();
    } catch (const DomainError& e) {
      f.message = e.what();
      f.flag_name = conditionName(e.condition());
    }
  });
}

template <class Model>
void requireCranes(const std::vector<const Model*>& models) {
  if (models.empty()) throw std::invalid_argument("an ensemble needs at least one crane");
  for (const Model* m : models)
    if (m == nullptr) throw std::invalid_argument("an ensemble's crane is null");
}
}  // namespace detail

// J (and with gradient, dJ/dU) of the same x0, grid, U and cost on every crane.
template <class Model>
BasicEnsembleCost<Model::nx, Model::nu> ensembleCost(
    const std::vector<const Model*>& models, const StateOf<Model>& x0,
    const Eigen::Ref<const Eigen::VectorXd>& t_grid,
    const Eigen::Ref<const ControlMatrixOf<Model>>& U, const CostOf<Model>& cost,
    const SolverOptions& opts, bool gradient) {
  constexpr int NX = Model::nx;
  detail::requireCranes(models);
  // the request is the same for every crane: reject a bad one here, once, by name
  detail::validateProblem(*models[0], x0, t_grid, U, opts);
  cost.validate(static_cast<int>(U.rows()));
  const std::size_t n = models.size();
  BasicEnsembleCost<NX, Model::nu> r;
  r.J = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(n),
                                  std::numeric_limits<double>::quiet_NaN());
  r.dJ_dU.assign(n, ControlMatrixOf<Model>());
  r.x_final = StateMatrixOf<Model>::Constant(static_cast<Eigen::Index>(n), NX,
                                             std::numeric_limits<double>::quiet_NaN());
  std::vector<long> steps(n, 0);
  SolverOptions o = opts;
  o.param_gradient = false;  // dJ/dU is what a plan needs; dJ/dp would double the backward work
  detail::forCranes(n, r.failures, [&](std::size_t i) {
    const auto k = static_cast<Eigen::Index>(i);
    if (gradient) {
      CostGradientOf<Model> g = costGradient(*models[i], x0, t_grid, U, cost, o);
      r.J[k] = g.J;
      r.dJ_dU[i] = std::move(g.dJ_dU);
      r.x_final.row(k) = g.x.row(g.x.rows() - 1);
      steps[i] = g.forward.steps;
    } else {
      const CostResultOf<Model> c = evaluateCost(*models[i], x0, t_grid, U, cost, o);
      r.J[k] = c.J;
      r.x_final.row(k) = c.x.row(c.x.rows() - 1);
      steps[i] = c.stats.steps;
    }
  });
  for (long s : steps) r.steps += s;
  return r;
}

// x(t_N) and its Jacobian dx(t_N)/dU on every crane, for Gauss-Newton planning over a
// scenario set: each interval is one step() with its forward sensitivities (A_k, B_k),
// chained backwards (dx_N/du_k = A_{N-1} ... A_{k+1} B_k). The explicit methods restart
// at each control jump anyway, so the chain is the same integration as simulate(), and
// its Jacobian is exact for the computed x(t_N) (the forward mode of the scheme).
// Column nu k + j of dx_dU is the derivative by U(k, j), the order of U's row-major data.
template <int NX>
struct BasicEnsembleJacobian {
  RowsOf<NX> x_final;                                            // S x nx, NaN rows on failure
  std::vector<Eigen::Matrix<double, NX, Eigen::Dynamic>> dx_dU;  // per crane, nx x nu N
  std::vector<EnsembleFailure> failures;
  long steps = 0;
};

template <class Model>
BasicEnsembleJacobian<Model::nx> ensembleFinalJacobian(
    const std::vector<const Model*>& models, const StateOf<Model>& x0,
    const Eigen::Ref<const Eigen::VectorXd>& t_grid,
    const Eigen::Ref<const ControlMatrixOf<Model>>& U, const SolverOptions& opts) {
  constexpr int NX = Model::nx, NU = Model::nu;
  detail::requireCranes(models);
  detail::validateProblem(*models[0], x0, t_grid, U, opts);
  const std::size_t n = models.size();
  const Eigen::Index N = U.rows();
  BasicEnsembleJacobian<NX> r;
  r.x_final = StateMatrixOf<Model>::Constant(static_cast<Eigen::Index>(n), NX,
                                             std::numeric_limits<double>::quiet_NaN());
  r.dx_dU.assign(n, Eigen::Matrix<double, NX, Eigen::Dynamic>());
  std::vector<long> steps(n, 0);
  detail::forCranes(n, r.failures, [&](std::size_t i) {
    std::vector<Eigen::Matrix<double, NX, NX>> A(static_cast<std::size_t>(N));
    std::vector<Eigen::Matrix<double, NX, NU>> B(static_cast<std::size_t>(N));
    StateOf<Model> x = x0;
    for (Eigen::Index k = 0; k < N; ++k) {
      const ControlOf<Model> u = U.row(k).transpose();
      StepResultOf<Model> s;
      try {
        s = step(*models[i], x, u, t_grid[k + 1] - t_grid[k], opts, StepSensitivity::state_control);
      } catch (const SolverError& e) {
        // step() measures time from the interval's start: report it on the grid's clock
        throw SolverError(e.flag(), e.flagName(), t_grid[k] + e.time(), e.solverMessage());
      }
      x = s.x;
      A[static_cast<std::size_t>(k)] = s.dx_dx;
      B[static_cast<std::size_t>(k)] = s.dx_du;
      steps[i] += s.stats.steps;
    }
    Eigen::Matrix<double, NX, Eigen::Dynamic> J(NX, NU * N);
    Eigen::Matrix<double, NX, NX> M = Eigen::Matrix<double, NX, NX>::Identity();
    for (Eigen::Index k = N - 1; k >= 0; --k) {
      J.template middleCols<NU>(NU * k).noalias() = M * B[static_cast<std::size_t>(k)];
      M = (M * A[static_cast<std::size_t>(k)]).eval();
    }
    r.x_final.row(static_cast<Eigen::Index>(i)) = x.transpose();
    r.dx_dU[i] = std::move(J);
  });
  for (long s : steps) r.steps += s;
  return r;
}

// The trajectory (grid states and dense output at t_eval) of the same run on every crane.
template <class Model>
BasicEnsembleTrajectories<Model::nx> ensembleSimulate(
    const std::vector<const Model*>& models, const StateOf<Model>& x0,
    const Eigen::Ref<const Eigen::VectorXd>& t_grid,
    const Eigen::Ref<const ControlMatrixOf<Model>>& U, const SolverOptions& opts,
    const Eigen::VectorXd& t_eval = Eigen::VectorXd()) {
  detail::requireCranes(models);
  detail::validateProblem(*models[0], x0, t_grid, U, opts);
  detail::validateTimes(t_grid, t_eval);
  BasicEnsembleTrajectories<Model::nx> r;
  r.runs.resize(models.size());
  detail::forCranes(models.size(), r.failures, [&](std::size_t i) {
    r.runs[i] = simulate(*models[i], x0, t_grid, U, opts, t_eval);
  });
  return r;
}

using EnsembleCost = BasicEnsembleCost<kNx, kNu>;
using EnsembleJacobian = BasicEnsembleJacobian<kNx>;
using EnsembleTrajectories = BasicEnsembleTrajectories<kNx>;
template <class M>
using EnsembleCostOf = BasicEnsembleCost<M::nx, M::nu>;
template <class M>
using EnsembleJacobianOf = BasicEnsembleJacobian<M::nx>;
template <class M>
using EnsembleTrajectoriesOf = BasicEnsembleTrajectories<M::nx>;

}  // namespace crane3d
