// The core without SUNDIALS: this target links crane3d::crane3d alone (Eigen and threads),
// so CRANE3D_HAS_CVODES is not defined. The CVODES methods are a named error before any
// work on every entry point; the explicit methods, the step, the ensembles, the EKF and the
// MPC work. References: central differences of the chained steps for dx(T)/dU, and the
// target the MPC must reach (physics of a rest-to-rest move: at the target, the rope
// vertical).
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "crane3d/control/closed_loop.hpp"
#include "crane3d/control/mpc.hpp"
#include "crane3d/identification/measurements.hpp"
#include "crane3d/sim/ensemble.hpp"
#include "crane3d/sim/scenarios.hpp"

#ifdef CRANE3D_HAS_CVODES
#error "test_core_only.cpp must be built without crane3d::cvodes"
#endif

using crane3d::CraneModel;
using crane3d::Method;
using crane3d::SolverOptions;
using crane3d::State;
using crane3d::UnavailableMethodError;

TEST_CASE("core only: bdf and adams are a named error on every entry point", "[core]") {
  const CraneModel model;
  const crane3d::Scenario sc = crane3d::transferScenario(10, 1.0);
  for (Method m : {Method::bdf, Method::adams}) {
    SolverOptions o;
    o.method = m;
    CHECK_THROWS_AS(crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o), UnavailableMethodError);
    CHECK_THROWS_AS(crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                    UnavailableMethodError);
    CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                    UnavailableMethodError);
    CHECK_THROWS_AS(crane3d::step(model, sc.x0, crane3d::Control::Zero(), 0.05, o),
                    UnavailableMethodError);
    CHECK_THROWS_AS(crane3d::Stepper(model, 0.05, o), UnavailableMethodError);
    const crane3d::Measurements meas(Eigen::VectorXd::Constant(1, 0.5),
                                     crane3d::RowMatrixXd::Zero(1, 1), {crane3d::Output::x_M});
    CHECK_THROWS_AS(crane3d::measurementResiduals(model, sc.x0, sc.t_grid, sc.U, meas, o),
                    UnavailableMethodError);
    crane3d::MpcOptions mo;
    mo.step = o;
    CHECK_THROWS_AS(crane3d::Mpc(model, mo), UnavailableMethodError);
    crane3d::EkfOptions eo;
    eo.step = o;
    CHECK_THROWS_AS(crane3d::Ekf(model, 0.05, eo), UnavailableMethodError);
    try {
      crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
    } catch (const UnavailableMethodError& e) {
      CHECK(e.method() == m);
      CHECK(std::string(e.what()).find("crane3d::cvodes") != std::string::npos);
    }
  }
}

TEST_CASE("core only: the ensemble's dx(T)/dU against central differences", "[core]") {
  const crane3d::Scenario sc = crane3d::transferScenario(8, 1.0);
  std::vector<CraneModel> models(2);
  crane3d::Params p;
  p.rope_length = 0.7;
  models[1] = CraneModel(p);
  const std::vector<const CraneModel*> ptrs{&models[0], &models[1]};
  SolverOptions o;
  o.method = Method::dop853;
  o.rtol = 1e-11;
  o.atol = 1e-13;
  const crane3d::EnsembleJacobian r =
      crane3d::ensembleFinalJacobian(ptrs, sc.x0, sc.t_grid, sc.U, o);
  const double h = 1e-4;  // central differences: error ~h^2 |x'''| ~ 1e-8 against 1e-5
  for (std::size_t i = 0; i < models.size(); ++i) {
    for (Eigen::Index c = 0; c < sc.U.size(); ++c) {
      crane3d::RowMatrixX2 up = sc.U, dn = sc.U;
      up(c / 2, c % 2) += h;
      dn(c / 2, c % 2) -= h;
      const auto xu = crane3d::simulate(models[i], sc.x0, sc.t_grid, up, o).x;
      const auto xd = crane3d::simulate(models[i], sc.x0, sc.t_grid, dn, o).x;
      const State fd = (xu.row(xu.rows() - 1) - xd.row(xd.rows() - 1)).transpose() / (2 * h);
      const State an = r.dx_dU[i].col(c);
      CHECK((an - fd).norm() <= 1e-5 * (1.0 + fd.norm()));
    }
  }
}

TEST_CASE("core only: the MPC moves the load to the target on a DOP853 plant", "[core]") {
  const CraneModel model;
  crane3d::MpcOptions o;
  State target = State::Zero();
  target[0] = 0.4;
  target[1] = -0.2;
  crane3d::Mpc mpc(model, o, target);
  SolverOptions plant;
  plant.method = Method::dop853;
  plant.rtol = 1e-9;
  State x = State::Zero();
  double worst_late = 0;
  for (int k = 0; k < 160; ++k) {
    const crane3d::Control u = mpc(k * o.dt, crane3d::sensorOutput(x));
    REQUIRE((u.array().abs() <= 30.0).all());
    x = crane3d::step(model, x, u, o.dt, plant).x;
    if (k * o.dt > 6.0) worst_late = std::max(worst_late, std::hypot(x[2], x[3]));
  }
  CHECK(std::hypot(x[0] - 0.4, x[1] + 0.2) < 0.01);
  CHECK(worst_late < 0.5 * M_PI / 180);
  CHECK(mpc.calls() == 160);
}
