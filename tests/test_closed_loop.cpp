// The closed loop (crane3d/closed_loop.hpp) against routes that do not share its loop: a
// controller that replays a schedule against the CVODES integration of that schedule,
// the measurements against eq. (4) written out, a linear output feedback against the
// recursion of the linearised, exactly discretised crane, the noise against its
// distribution, the delay against the undelayed run, and its bad inputs.
#include <catch2/catch.hpp>
#include <cmath>
#include <stdexcept>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "crane3d/control/closed_loop.hpp"
#include "support.hpp"

using namespace testing;
using crane3d::ClosedLoopOptions;
using crane3d::Control;
using crane3d::Measurement;
using crane3d::RowMatrixX2;

namespace {

// u_k = U.row(k): the controller of an open-loop plan, indexed by the sample's time
struct Replay {
  RowMatrixX2 U;
  double dt;
  std::vector<Measurement>* seen = nullptr;
  Control operator()(double t, const Measurement& y) const {
    if (seen) seen->push_back(y);
    return U.row(std::lround(t / dt)).transpose();
  }
};

RowMatrixX2 schedule(long K, double dt) {
  RowMatrixX2 U(K, 2);
  for (long k = 0; k < K; ++k) {
    const double t = static_cast<double>(k) * dt;
    U.row(k) << 12 * std::sin(2.1 * t) + 3, 8 * std::cos(1.3 * t) - 2;
  }
  return U;
}

Vec8 swinging() {
  Vec8 x = Vec8::Zero();
  x << 0.1, -0.2, 0.15, -0.1, 0.2, 0.1, -0.3, 0.25;
  return x;
}

}  // namespace

TEST_CASE("Closed loop: a replayed schedule reproduces the CVODES simulation of it",
          "[closed_loop]") {
  const CraneModel model{Params{}};
  const double dt = 0.02, T = 2.0;
  const long K = 100;
  Replay ctrl{schedule(K, dt), dt};
  ClosedLoopOptions o;
  o.solver.rtol = 1e-10;
  o.solver.atol = 1e-12;
  const auto r = crane3d::simulateClosedLoop(model, swinging(), ctrl, dt, T, o);
  REQUIRE(r.t.size() == K + 1);
  REQUIRE(r.x.rows() == K + 1);
  REQUIRE(r.u.rows() == K);
  REQUIRE(r.y.rows() == K);
  REQUIRE(r.solve_times.size() == K);
  CHECK(r.held_controls == 0);
  CHECK(r.t[K] == Approx(T).epsilon(1e-15));
  CHECK((r.u - ctrl.U).cwiseAbs().maxCoeff() == 0.0);

  Eigen::VectorXd grid(K + 1);
  for (long k = 0; k <= K; ++k) grid[k] = static_cast<double>(k) * dt;
  crane3d::SolverOptions bdf;
  bdf.method = crane3d::Method::bdf;
  bdf.rtol = 1e-11;
  bdf.atol = 1e-13;
  const auto ref = crane3d::simulate(model, swinging(), grid, ctrl.U, bdf);
  const double err = (r.x - ref.x).cwiseAbs().maxCoeff();
  INFO("max |x_closed_loop - x_cvodes| = " << err);
  CHECK(err < 1e-7);
  // the motion is large enough that a shifted control would show
  CHECK((ref.x.bottomRows(K) - ref.x.topRows(K)).cwiseAbs().maxCoeff() > 1e-2);

  // y = (x_M, y_M, beta_x, beta_y) of the state at the sample: sin a_x = cos a_y sin b_x,
  // a_y = b_y (eq. 4), and the cart positions as they are
  for (long k = 0; k < K; ++k) {
    CHECK(r.y(k, 0) == r.x(k, 0));
    CHECK(r.y(k, 1) == r.x(k, 1));
    CHECK(std::sin(r.y(k, 2)) * std::cos(r.x(k, 3)) == Approx(std::sin(r.x(k, 2))).margin(1e-15));
    CHECK(r.y(k, 3) == r.x(k, 3));
    CHECK(r.solve_times[k] >= 0.0);
  }
}

TEST_CASE("Closed loop: a linear output feedback follows the linearised discrete loop",
          "[closed_loop]") {
  // Viscous friction keeps the crane smooth at rest, so for small motions the plant is
  // its linearisation to first order. Exact zero-order-hold discretisation from
  // exp([A B; 0 0] dt), C = the linearised measurement (beta = alpha at rest), and a
  // feedback u_k = -G y_{k-d} with velocities from differences of the seen measurements:
  // a recursion written here, independent of the loop under test.
  Params p;
  p.friction = crane3d::FrictionKind::viscous;
  const CraneModel model{p};
  CraneData d;
  model.calc(d, Vec8::Zero(), Vec2::Zero());
  model.calcDiff(d, Vec8::Zero(), Vec2::Zero());
  const double dt = 0.02, T = 4.0;
  const long K = 200;
  Eigen::Matrix<double, 10, 10> M = Eigen::Matrix<double, 10, 10>::Zero();
  M.topLeftCorner<8, 8>() = d.df_dx;
  M.topRightCorner<8, 2>() = d.df_du;
  const Eigen::Matrix<double, 10, 10> E = (M * dt).exp();
  const Mat8 Ad = E.topLeftCorner<8, 8>();
  const Eigen::Matrix<double, 8, 2> Bd = E.topRightCorner<8, 2>();
  // position, position rate, angle, angle rate per axis
  const double kp = 30, kd = 15, ka = 40, kw = 4;
  auto law = [&](const Measurement& y, const Measurement& y_prev) {
    const Measurement v = (y - y_prev) / dt;
    Control u;
    for (int i = 0; i < 2; ++i) u[i] = -kp * y[i] - kd * v[i] + ka * y[2 + i] + kw * v[2 + i];
    return u;
  };
  Vec8 x0 = Vec8::Zero();
  x0 << 0.01, -0.008, 0.004, -0.003, 0, 0, 0, 0;

  for (long delay : {0L, 2L}) {
    INFO("delay_steps = " << delay);
    Measurement prev = Measurement::Zero();
    bool first = true;
    auto ctrl = [&](double, const Measurement& y) {
      if (first) prev = y;
      first = false;
      const Control u = law(y, prev);
      prev = y;
      return u;
    };
    ClosedLoopOptions o;
    o.delay_steps = delay;
    o.solver.rtol = 1e-10;
    o.solver.atol = 1e-12;
    const auto r = crane3d::simulateClosedLoop(model, x0, ctrl, dt, T, o);

    auto linear = [&](long dl) {
      std::vector<Vec8> x(K + 1);
      std::vector<Measurement> y(K);
      x[0] = x0;
      Measurement yp = Measurement::Zero();
      double amplitude = 0;
      for (long k = 0; k < K; ++k) {
        const Vec8& xs = x[k - dl >= 0 ? k - dl : 0];
        Measurement yk;
        yk << xs[0], xs[1], xs[2], xs[3];
        const Control u = law(yk, k == 0 ? yk : yp);
        yp = yk;
        x[k + 1] = Ad * x[k] + Bd * u;
        amplitude = std::max(amplitude, x[k + 1].cwiseAbs().maxCoeff());
      }
      double err = 0;
      for (long k = 0; k <= K; ++k)
        err = std::max(err, (r.x.row(k).transpose() - x[k]).cwiseAbs().maxCoeff());
      return std::make_pair(err, amplitude);
    };
    const auto [err, amplitude] = linear(delay);
    const auto [err_shifted, amplitude_shifted] = linear(delay + 1);
    INFO("linear loop: amplitude " << amplitude << ", off by " << err << "; one more sample of "
                                   << "delay off by " << err_shifted);
    // second order in an amplitude of ~1e-2 (measured: 1.3e-7 of 1.5e-2)
    CHECK(err < 1e-3 * amplitude);
    // the comparison sees one sample of delay
    CHECK(err_shifted > 5 * err);
    // the feedback acts: the crane is brought back towards the origin
    CHECK(r.x.row(K).cwiseAbs().maxCoeff() < 0.5 * x0.cwiseAbs().maxCoeff());
    (void)amplitude_shifted;
  }
}

TEST_CASE("Closed loop: measurement noise has the requested distribution, per seed",
          "[closed_loop]") {
  // At rest with no force the state stays exactly zero, so the measurements are the noise.
  const CraneModel model{Params{}};
  const double dt = 0.01, T = 100.0;
  ClosedLoopOptions o;
  o.noise_position = 1e-3;
  o.noise_angle = 3e-3;
  o.seed = 7;
  auto zero = [](double, const Measurement&) { return Control(Control::Zero()); };
  const auto r = crane3d::simulateClosedLoop(model, Vec8::Zero(), zero, dt, T, o);
  const long n = r.y.rows();
  const double nd = static_cast<double>(n);
  REQUIRE(n == 10000);
  CHECK(r.x.cwiseAbs().maxCoeff() == 0.0);
  for (int i = 0; i < 4; ++i) {
    const double sd = i < 2 ? o.noise_position : o.noise_angle;
    const double mean = r.y.col(i).mean();
    const double var = (r.y.col(i).array() - mean).square().sum() / (nd - 1);
    INFO("channel " << i << ": mean " << mean << ", std " << std::sqrt(var));
    CHECK(std::abs(mean) < 4 * sd / std::sqrt(nd));
    // the standard error of a variance estimate is var sqrt(2 / (n - 1))
    CHECK(std::abs(var / (sd * sd) - 1) < 4 * std::sqrt(2.0 / (nd - 1)));
    for (int j = 0; j < i; ++j) {
      const double c = (r.y.col(i).array() * r.y.col(j).array()).mean() /
                       (sd * (j < 2 ? o.noise_position : o.noise_angle));
      CHECK(std::abs(c) < 4 / std::sqrt(nd));
    }
  }
  // successive samples are independent
  const double lag = (r.y.col(0).head(n - 1).array() * r.y.col(0).tail(n - 1).array()).mean() /
                     (o.noise_position * o.noise_position);
  CHECK(std::abs(lag) < 4 / std::sqrt(nd));
  // one seed, one sequence; another seed, another
  const auto again = crane3d::simulateClosedLoop(model, Vec8::Zero(), zero, dt, T, o);
  CHECK((again.y - r.y).cwiseAbs().maxCoeff() == 0.0);
  o.seed = 8;
  const auto other = crane3d::simulateClosedLoop(model, Vec8::Zero(), zero, dt, T, o);
  CHECK((other.y - r.y).cwiseAbs().maxCoeff() > 1e-3);
}

TEST_CASE("Closed loop: a delayed controller sees the measurement of d samples earlier",
          "[closed_loop]") {
  const CraneModel model{Params{}};
  const double dt = 0.05, T = 1.0;
  const long K = 20;
  std::vector<Measurement> seen0, seen3;
  Replay c0{schedule(K, dt), dt, &seen0}, c3{schedule(K, dt), dt, &seen3};
  ClosedLoopOptions o;
  o.noise_position = 1e-3;
  o.noise_angle = 1e-3;
  o.seed = 3;
  const auto r0 = crane3d::simulateClosedLoop(model, swinging(), c0, dt, T, o);
  o.delay_steps = 3;
  const auto r3 = crane3d::simulateClosedLoop(model, swinging(), c3, dt, T, o);
  REQUIRE(seen0.size() == std::size_t(K));
  REQUIRE(seen3.size() == std::size_t(K));
  // the replayed controls do not depend on y: one plant trajectory, one noise sequence
  CHECK((r0.x - r3.x).cwiseAbs().maxCoeff() == 0.0);
  for (long k = 0; k < K; ++k) {
    INFO("k = " << k);
    CHECK((seen3[k] - seen0[k >= 3 ? k - 3 : 0]).cwiseAbs().maxCoeff() == 0.0);
    CHECK((r3.y.row(k).transpose() - seen3[k]).cwiseAbs().maxCoeff() == 0.0);
    CHECK((r0.y.row(k).transpose() - seen0[k]).cwiseAbs().maxCoeff() == 0.0);
  }
  // the state moves, so a delay that did nothing would fail the check above
  CHECK((seen0[4] - seen0[1]).cwiseAbs().maxCoeff() > 1e-2);
}

TEST_CASE("Closed loop: bad input and bad controls are named errors or counted holds",
          "[closed_loop]") {
  const CraneModel model{Params{}};
  auto zero = [](double, const Measurement&) { return Control(Control::Zero()); };
  const Vec8 x0 = Vec8::Zero();
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, zero, 0.0, 1.0),
                    Catch::Contains("dt must be finite and > 0"));
  CHECK_THROWS_AS(crane3d::simulateClosedLoop(model, x0, zero, -0.1, 1.0), std::invalid_argument);
  CHECK_THROWS_AS(crane3d::simulateClosedLoop(model, x0, zero, NAN, 1.0), std::invalid_argument);
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, zero, 0.1, 0.05),
                    Catch::Contains("T must be finite and >= dt"));
  Vec8 bad = x0;
  bad[5] = INFINITY;
  CHECK_THROWS_AS(crane3d::simulateClosedLoop(model, bad, zero, 0.1, 1.0), crane3d::DomainError);
  bad = x0;
  bad[2] = 2.0;  // |alpha_x| >= pi/2
  CHECK_THROWS_AS(crane3d::simulateClosedLoop(model, bad, zero, 0.1, 1.0), crane3d::DomainError);
  ClosedLoopOptions o;
  o.noise_angle = -1;
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, zero, 0.1, 1.0, o),
                    Catch::Contains("noise_angle"));
  o = ClosedLoopOptions();
  o.delay_steps = -1;
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, zero, 0.1, 1.0, o),
                    Catch::Contains("delay_steps"));

  // NaN at the fourth sample
  auto nan_at_3 = [](double t, const Measurement&) {
    Control u(5.0 + t, -2.0);
    if (std::lround(t / 0.1) == 3) u[1] = NAN;
    return u;
  };
  try {
    crane3d::simulateClosedLoop(model, x0, nan_at_3, 0.1, 1.0);
    FAIL("no ControllerError");
  } catch (const crane3d::ControllerError& e) {
    CHECK(e.step() == 3);
    CHECK(e.time() == Approx(0.3));
    CHECK(e.size() == 2);
    CHECK(e.values()[0] == Approx(5.3));
    CHECK(std::isnan(e.values()[1]));
    CHECK_THAT(e.what(), Catch::Contains("step 3") && Catch::Contains("non-finite"));
  }
  auto three = [](double, const Measurement&) { return Eigen::VectorXd(Eigen::VectorXd::Ones(3)); };
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, three, 0.1, 1.0),
                    Catch::Contains("returned 3 entries"));

  // hold: the last good control replaces the bad one, and is counted
  o = ClosedLoopOptions();
  o.on_bad_control = crane3d::BadControl::hold;
  const auto r = crane3d::simulateClosedLoop(model, x0, nan_at_3, 0.1, 1.0, o);
  CHECK(r.held_controls == 1);
  CHECK(r.u(3, 0) == r.u(2, 0));
  CHECK(r.u(3, 1) == -2.0);
  CHECK(r.u(4, 0) == Approx(5.4));
  // before any good control, zero force is held
  auto always_nan = [](double, const Measurement&) { return Control(NAN, NAN); };
  const auto rz = crane3d::simulateClosedLoop(model, x0, always_nan, 0.1, 1.0, o);
  CHECK(rz.held_controls == 10);
  CHECK(rz.u.cwiseAbs().maxCoeff() == 0.0);

  // a controller's own exception passes through unchanged
  auto throws = [](double t, const Measurement&) -> Control {
    if (t > 0.25) throw std::runtime_error("controller gave up");
    return Control::Zero();
  };
  CHECK_THROWS_WITH(crane3d::simulateClosedLoop(model, x0, throws, 0.1, 1.0), "controller gave up");

  // a plant driven out of its domain names the step
  auto shove = [](double, const Measurement&) { return Control(1e6, 0.0); };
  try {
    crane3d::simulateClosedLoop(model, x0, shove, 0.1, 5.0);
    FAIL("no ClosedLoopDomainError");
  } catch (const crane3d::ClosedLoopDomainError& e) {
    INFO(e.what());
    CHECK(e.step() >= 0);
    const double ts = static_cast<double>(e.step()) * 0.1;
    CHECK(e.time() >= ts);
    CHECK(e.time() <= ts + 0.1 + 1e-12);
    CHECK_THAT(e.what(), Catch::StartsWith("closed-loop step "));
    const crane3d::IntegrationDomainError& base = e;  // still catchable as the plant's error
    CHECK(!base.status().ok());
  }
}
