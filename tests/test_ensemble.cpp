// Ensembles of cranes (crane3d/ensemble.hpp): every crane's result is what the single-crane
// functions give for it, whatever the thread count; dx(T)/dU of the chained steps against
// central differences of an independent integrator (CVODES BDF); a failing crane is an
// entry, not an exception; invalid requests still throw.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "crane3d/sim/ensemble.hpp"
#include "crane3d/sim/scenarios.hpp"
#include "support.hpp"

using crane3d::CraneModel;
using crane3d::Params;
using crane3d::RowMatrixX2;
using crane3d::SolverOptions;

namespace {

std::vector<CraneModel> ropes(std::vector<double> lengths) {
  std::vector<CraneModel> out;
  for (double l : lengths) {
    Params p;
    p.rope_length = l;
    out.emplace_back(p);
  }
  return out;
}

std::vector<const CraneModel*> pointers(const std::vector<CraneModel>& ms) {
  std::vector<const CraneModel*> out;
  for (const auto& m : ms) out.push_back(&m);
  return out;
}

}  // namespace

TEST_CASE("an ensemble's costs and gradients are each crane's, on any thread count", "[ensemble]") {
  const crane3d::Scenario sc = crane3d::transferScenario(20, 2.0);
  const auto models = ropes({0.4, 0.5, 0.6, 0.7});
  SolverOptions o;
  o.method = crane3d::Method::dop853;
  o.param_gradient = false;  // as the ensemble runs it
  for (int threads : {1, 2}) {
    crane3d::batch::setNumThreads(threads);
    const crane3d::EnsembleCost r =
        crane3d::ensembleCost(pointers(models), sc.x0, sc.t_grid, sc.U, sc.cost, o, true);
    REQUIRE(r.failed() == 0);
    for (std::size_t i = 0; i < models.size(); ++i) {
      const crane3d::CostGradient g =
          crane3d::costGradient(models[i], sc.x0, sc.t_grid, sc.U, sc.cost, o);
      CHECK(r.J[static_cast<Eigen::Index>(i)] == g.J);  // the same computation, bit for bit
      CHECK((r.dJ_dU[i] - g.dJ_dU).cwiseAbs().maxCoeff() == 0.0);
    }
    CHECK(std::abs(r.J[0] - r.J[3]) > 1e-3 * std::abs(r.J[0]));  // the cranes differ
  }
  crane3d::batch::setNumThreads(0);
}

TEST_CASE("dx(T)/dU of the chained steps against central differences of BDF", "[ensemble]") {
  const crane3d::Scenario sc = crane3d::transferScenario(10, 1.0);
  const auto models = ropes({0.45, 0.55});
  SolverOptions o;
  o.method = crane3d::Method::dop853;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  const crane3d::EnsembleJacobian r =
      crane3d::ensembleFinalJacobian(pointers(models), sc.x0, sc.t_grid, sc.U, o);
  REQUIRE(r.failures.size() == 2);
  SolverOptions bdf;
  bdf.rtol = 1e-11;
  bdf.atol = 1e-13;
  const double h = 1e-4;
  for (std::size_t i = 0; i < models.size(); ++i) {
    REQUIRE(!r.failures[i]);
    const auto ref = crane3d::simulate(models[i], sc.x0, sc.t_grid, sc.U, bdf);
    CHECK((r.x_final.row(static_cast<Eigen::Index>(i)) - ref.x.row(10)).cwiseAbs().maxCoeff() <
          1e-8);
    for (int col : {0, 5, 19}) {
      RowMatrixX2 up = sc.U, dn = sc.U;
      up(col / 2, col % 2) += h;
      dn(col / 2, col % 2) -= h;
      const crane3d::State xp =
          crane3d::simulate(models[i], sc.x0, sc.t_grid, up, bdf).x.row(10).transpose();
      const crane3d::State xm =
          crane3d::simulate(models[i], sc.x0, sc.t_grid, dn, bdf).x.row(10).transpose();
      const crane3d::State fd = (xp - xm) / (2 * h);
      CHECK((r.dx_dU[i].col(col) - fd).cwiseAbs().maxCoeff() <
            1e-6 * std::max(1.0, fd.cwiseAbs().maxCoeff()));
    }
  }
}

TEST_CASE("a failing crane is an entry; a bad request throws", "[ensemble]") {
  // full force at the short rope's resonance swings its load up to the horizontal
  const int N = 120;
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N + 1, 0.0, 6.0);
  RowMatrixX2 U = RowMatrixX2::Zero(N, 2);
  const double w = std::sqrt(9.81 / 0.1);
  for (int k = 0; k < N; ++k) U(k, 0) = std::sin(w * t[k]) >= 0 ? 30.0 : -30.0;
  const auto models = ropes({0.1, 2.0});
  SolverOptions o;
  o.method = crane3d::Method::dop853;
  o.max_steps = 20000;
  const crane3d::EnsembleTrajectories r =
      crane3d::ensembleSimulate(pointers(models), crane3d::State::Zero(), t, U, o);
  REQUIRE(r.failures.size() == 2);
  CHECK(r.failures[0]);
  CHECK(!r.failures[0].flag_name.empty());
  CHECK(r.failures[0].t > 0.0);
  CHECK(!r.failures[1]);
  CHECK(r.runs[1].x.rows() == N + 1);
  CHECK(r.runs[0].x.rows() == 0);

  std::vector<const CraneModel*> none;
  CHECK_THROWS_AS(crane3d::ensembleSimulate(none, crane3d::State::Zero(), t, U, o),
                  std::invalid_argument);
  Eigen::VectorXd backwards = t.reverse();
  CHECK_THROWS_AS(
      crane3d::ensembleSimulate(pointers(models), crane3d::State::Zero(), backwards, U, o),
      std::invalid_argument);
}
