// The MPC on a model other than the crane (control/mpc.hpp's MpcOf<M>): the damped
// oscillator of tests/models/oscillator.hpp, a linear system, where the controller's
// optimum has an independent form. With the bounds inactive, the box DDP on the exact
// discretisation with the Riccati terminal cost is the infinite-horizon LQR, so its first
// control is -K x0 with K from the matrix exponential's (Ad, Bd) and a Riccati recursion
// written here (not the library's solveDare); with the bounds active it stays inside them
// and beats the clipped LQR plan; and in closed loop through its EKF it brings the mass to
// rest. The closed loop (control/closed_loop.hpp) on the same model: an output feedback
// against the linear recursion of the exact discretisation, the sensor noise's level, and
// a control of the wrong size as a named error.
#include <Eigen/Dense>
#include <catch2/catch.hpp>
#include <cmath>
#include <unsupported/Eigen/MatrixFunctions>

#include "crane3d/control/closed_loop.hpp"
#include "crane3d/control/mpc.hpp"
#include "models/oscillator.hpp"

namespace {

using crane3d::test::OscillatorModel;
using Mpc = crane3d::MpcOf<OscillatorModel>;
using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

Mpc::Options options() {
  Mpc::Options o;
  o.horizon = 30;
  o.dt = 0.1;
  o.q = Vec2(10.0, 1.0);
  o.r = Mpc::Control::Constant(0.5);
  o.u_min = Mpc::Control::Constant(-1e3);
  o.u_max = Mpc::Control::Constant(1e3);
  o.max_iterations = 20;
  o.max_rollouts = 100;
  o.tolerance = 1e-12;
  // the rollouts' step far tighter than the comparison, so that what is compared is the
  // controller, not the integrator
  o.step.rtol = 1e-12;
  o.step.atol = 1e-14;
  o.estimator.process_std = Vec2(1e-4, 1e-3);
  o.estimator.measurement_std = Mpc::Measurement::Constant(1e-4);
  // the first estimate's velocity is 0: its uncertainty covers the 0.5 m/s of the start
  o.estimator.initial_std = Vec2(1e-3, 1.0);
  return o;
}

// x+ = Ad x + Bd u for u held over dt: the exponential of [[A, B], [0, 0]] dt
void discretise(const OscillatorModel& model, double dt, Mat2& Ad, Vec2& Bd) {
  const Eigen::Matrix3d E = (crane3d::test::augmentedDynamics(model) * dt).exp();
  Ad = E.topLeftCorner<2, 2>();
  Bd = E.topRightCorner<2, 1>();
}

// K of u = -K x: the Riccati difference equation to its fixed point,
// K = (R + B'PB)^-1 B'PA, P <- Q + A'P(A - BK)
Eigen::RowVector2d lqrGain(const Mat2& A, const Vec2& B, const Mat2& Q, double R) {
  Mat2 P = Q;
  Eigen::RowVector2d K = Eigen::RowVector2d::Zero();
  for (int it = 0; it < 100000; ++it) {
    K = (B.transpose() * P * A) / (R + B.dot(P * B));
    const Mat2 next = Q + A.transpose() * P * (A - B * K);
    const double change = (next - P).norm();
    P = next;
    if (change <= 1e-15 * P.norm()) break;
  }
  return K;
}

crane3d::ClosedLoopOptionsOf<OscillatorModel> loopOptions(double noise, double rtol) {
  crane3d::ClosedLoopOptionsOf<OscillatorModel> o;
  o.solver.method = crane3d::Method::dop853;
  o.solver.rtol = rtol;
  o.solver.atol = 1e-2 * rtol;
  o.noise_std[0] = noise;
  o.seed = 7;
  return o;
}

}  // namespace

TEST_CASE("MpcOf<oscillator>: without active bounds the first control is the LQR's -K x0",
          "[models][mpc]") {
  const OscillatorModel model;
  const Mpc::Options o = options();
  Mpc mpc(model, o);
  Mat2 Ad;
  Vec2 Bd;
  discretise(model, o.dt, Ad, Bd);
  const Eigen::RowVector2d K = lqrGain(Ad, Bd, Mat2(o.q.asDiagonal()), o.r[0]);
  for (const Vec2& x0 : {Vec2(0.5, 0.0), Vec2(-0.2, 0.8), Vec2(1.0, -1.0)}) {
    mpc.reset();
    const double u0 = mpc.solveFromState(0.0, x0)[0];
    const double want = -K.dot(x0);
    INFO("x0 = " << x0.transpose() << ", u0 = " << u0 << ", -K x0 = " << want);
    CHECK(mpc.lastStats().converged);
    CHECK(std::abs(u0 - want) <= 1e-6 * (1 + std::abs(want)));
    // the whole plan is the LQR's closed loop on the exact discretisation
    Vec2 x = x0;
    for (int k = 0; k < o.horizon; ++k) {
      const double uk = -K.dot(x);
      CHECK(std::abs(mpc.plan()(k, 0) - uk) <= 1e-6 * (1 + std::abs(uk)));
      x = Ad * x + Bd * uk;
    }
  }
}

TEST_CASE("MpcOf<oscillator>: active bounds hold and the plan beats the clipped LQR plan",
          "[models][mpc]") {
  const OscillatorModel model;
  Mpc::Options o = options();
  o.u_min = Mpc::Control::Constant(-0.5);
  o.u_max = Mpc::Control::Constant(0.4);
  Mpc mpc(model, o);
  Mat2 Ad;
  Vec2 Bd;
  discretise(model, o.dt, Ad, Bd);
  const Eigen::RowVector2d K = lqrGain(Ad, Bd, Mat2(o.q.asDiagonal()), o.r[0]);
  const Vec2 x0(1.0, 0.5);
  // the unconstrained first control is far outside the box
  REQUIRE(-K.dot(x0) < o.u_min[0] - 1.0);
  mpc.solveFromState(0.0, x0);
  const Mpc::ControlRows U = mpc.plan();
  CHECK(U.minCoeff() >= o.u_min[0]);
  CHECK(U.maxCoeff() <= o.u_max[0]);
  CHECK(U(0, 0) == o.u_min[0]);  // the first push is the bound
  Mpc::ControlRows clipped(o.horizon, 1);
  Vec2 x = x0;
  for (int k = 0; k < o.horizon; ++k) {
    clipped(k, 0) = std::min(std::max(-K.dot(x), o.u_min[0]), o.u_max[0]);
    x = Ad * x + Bd * clipped(k, 0);
  }
  CHECK(mpc.cost(0.0, x0, U) < mpc.cost(0.0, x0, clipped));
}

TEST_CASE("MpcOf<oscillator>: in closed loop through its EKF the mass comes to rest",
          "[models][mpc]") {
  const OscillatorModel model;
  Mpc::Options o = options();
  o.max_iterations = 1;  // the real-time iteration, as on the crane
  o.max_rollouts = 2;
  o.step = crane3d::controllerStepOptions();
  Mpc mpc(model, o);
  Vec2 x(0.8, -0.5);
  for (int k = 0; k < 200; ++k) {
    const Mpc::Measurement y = model.sensor(x);
    const Mpc::Control u = mpc(k * o.dt, y);
    REQUIRE(std::isfinite(u[0]));
    x = crane3d::step(model, x, u, o.dt, crane3d::controllerStepOptions()).x;
  }
  // uncontrolled, the damping alone (c / 2m = 0.15 /s) would leave ~5 cm after 20 s
  INFO("x(20 s) = " << x.transpose());
  CHECK(x.norm() < 1e-4);
  CHECK(mpc.estimator().resets() == 0);
}

TEST_CASE("MpcOf<oscillator>: a model without MPC defaults must be given its weights",
          "[models][mpc]") {
  const OscillatorModel model;
  Mpc::Options o = options();
  o.q = crane3d::MpcDefaults<OscillatorModel>::q();  // NaN: none given
  CHECK_THROWS_AS(Mpc(model, o), crane3d::ControllerSettingError);
  CHECK_THROWS_WITH(Mpc(model, o), Catch::Contains("q[0]"));
  o = options();
  o.u_max = crane3d::MpcDefaults<OscillatorModel>::u_max();
  CHECK_THROWS_WITH(Mpc(model, o), Catch::Contains("u_min[0]") || Catch::Contains("u_max[0]"));
  o = options();
  o.q_terminal = Eigen::VectorXd::Ones(8);  // the crane's length, not the model's
  CHECK_THROWS_WITH(Mpc(model, o), Catch::Contains("or 2"));
}

TEST_CASE("simulateClosedLoop<oscillator>: an output feedback follows the linear recursion",
          "[models][closed_loop]") {
  const OscillatorModel model;
  const double dt = 0.05, T = 5.0, kp = 3.0;
  const auto o = loopOptions(0.0, 1e-12);
  const Vec2 x0(0.6, -0.3);
  const auto r = crane3d::simulateClosedLoop(
      model, x0,
      [&](double, const Eigen::Matrix<double, 1, 1>& y) {
        return Eigen::Matrix<double, 1, 1>(-kp * y[0]);
      },
      dt, T, o);
  Mat2 Ad;
  Vec2 Bd;
  discretise(model, dt, Ad, Bd);
  // u = -kp q: x+ = (Ad - Bd kp C) x with C = (1, 0)
  Mat2 Acl = Ad;
  Acl.col(0) -= kp * Bd;
  REQUIRE(r.x.rows() == 101);
  Vec2 x = x0;
  double worst = 0;
  for (Eigen::Index k = 0; k < r.x.rows(); ++k) {
    worst = std::max(worst, (r.x.row(k).transpose() - x).norm());
    if (k < r.u.rows()) {
      CHECK(r.y(k, 0) == r.x(k, 0));  // no noise: y = h(x), the position
      CHECK(r.u(k, 0) == Approx(-kp * r.x(k, 0)).epsilon(1e-15).margin(1e-15));
    }
    x = Acl * x;
  }
  CHECK(worst <= 1e-9);
}

TEST_CASE("simulateClosedLoop<oscillator>: sensor noise of the given level; bad controls named",
          "[models][closed_loop]") {
  const OscillatorModel model;
  auto o = loopOptions(0.01, 1e-6);
  const auto hold_still = [](double, const Eigen::Matrix<double, 1, 1>&) {
    return Eigen::Matrix<double, 1, 1>(0.0);
  };
  // at rest, the measurements are the noise alone
  const auto r = crane3d::simulateClosedLoop(model, Vec2::Zero(), hold_still, 0.01, 40.0, o);
  const double n = static_cast<double>(r.y.rows());
  const double mean = r.y.col(0).mean();
  const double sd = std::sqrt((r.y.col(0).array() - mean).square().sum() / (n - 1));
  CHECK(std::abs(mean) < 4 * 0.01 / std::sqrt(n));
  CHECK(std::abs(sd / 0.01 - 1) < 4 / std::sqrt(2 * n));
  o.noise_std[0] = -1.0;
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, Vec2::Zero(), hold_still, 0.01, 1.0, o),
                    Catch::Contains("noise_std[0]"));
  o.noise_std[0] = 0.0;
  const auto two = [](double, const Eigen::Matrix<double, 1, 1>&) {
    return Eigen::Vector2d(1.0, 2.0);
  };
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, Vec2::Zero(), two, 0.01, 1.0, o),
                    Catch::Contains("returned 2 entries, expected 1 (u)"));
}
