// The nonlinear MPC and its extended Kalman filter: first-order optimality of the DDP
// solution against central differences of a cost computed here from BDF trajectories,
// the box bounds held exactly, the filter's velocities converging to the true ones on a
// noise-free plant (integrated by BDF, measured through eq. (4) directly), the closed
// loop reaching the target, and bad input.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "crane3d/control/mpc.hpp"

using crane3d::Control;
using crane3d::CraneModel;
using crane3d::Measurement;
using crane3d::Mpc;
using crane3d::MpcOptions;
using crane3d::RowMatrixX2;
using crane3d::SolverOptions;
using crane3d::State;

namespace {

State target(double x, double y) {
  State s = State::Zero();
  s[0] = x;
  s[1] = y;
  return s;
}

SolverOptions bdf(double rtol) {
  SolverOptions o;
  o.method = crane3d::Method::bdf;
  o.rtol = rtol;
  o.atol = 1e-13;
  return o;
}

// The lab sensors written from eq. (4): sin a_x = cos a_y sin b_x, a_y = b_y.
Measurement measure(const State& x) {
  Measurement y;
  y << x[0], x[1], std::asin(std::sin(x[2]) / std::cos(x[3])), x[3];
  return y;
}

// The MPC objective written out here: quadratic tracking of a fixed target, the soft
// rope bound, on a BDF trajectory of the piecewise-constant U (not the MPC's rollout).
double independentCost(const CraneModel& model, const MpcOptions& o, const Mpc::Mat8& Qf,
                       const State& x0, const State& xr, const RowMatrixX2& U) {
  const int N = static_cast<int>(U.rows());
  Eigen::VectorXd grid(N + 1);
  for (int k = 0; k <= N; ++k) grid[k] = k * o.dt;
  const crane3d::Trajectory tr = crane3d::simulate(model, x0, grid, U, bdf(1e-12));
  const double s2 = std::pow(std::sin(o.max_rope_angle), 2);
  auto pen = [&](const State& x) {
    const double e = (std::pow(std::sin(x[2]), 2) + std::pow(std::sin(x[3]), 2) - s2) / s2;
    return e > 0 ? o.rope_angle_weight * e * e : 0.0;
  };
  double J = 0;
  for (int k = 0; k < N; ++k) {
    const State dx = tr.x.row(k).transpose() - xr;
    J += (dx.array().square() * o.q.array()).sum() +
         (U.row(k).transpose().array().square() * o.r.array()).sum() + pen(tr.x.row(k));
  }
  const State dN = tr.x.row(N).transpose() - xr;
  return J + dN.dot(Qf * dN) + pen(tr.x.row(N));
}

}  // namespace

TEST_CASE("mpc: the DDP solution satisfies the box KKT conditions of an independent cost",
          "[mpc]") {
  const CraneModel model;
  MpcOptions o;
  o.horizon = 12;
  o.dt = 0.05;
  o.u_min << -12.0, -20.0;  // tight enough that the bound is active early on
  o.u_max << 12.0, 8.0;
  o.max_iterations = 200;
  o.max_rollouts = 2000;
  o.tolerance = 1e-13;
  o.step.rtol = 1e-11;  // the optimum of the discretised problem, to compare with BDF's
  o.step.atol = 1e-13;
  o.max_rope_angle = 0.02;  // the soft bound active too
  const State xr = target(0.4, -0.3);
  Mpc mpc(model, o, xr);
  State x0 = State::Zero();
  x0[2] = 0.01;
  x0[5] = 0.05;
  mpc.solveFromState(0.0, x0);
  REQUIRE(mpc.history().back().converged);
  const RowMatrixX2 U = mpc.plan();
  const double J = independentCost(model, o, mpc.terminalWeight(), x0, xr, U);
  CHECK(mpc.history().back().cost == Approx(J).epsilon(1e-8));

  const double h = 1e-4;
  int active = 0, free = 0;
  double gmax0 = 0;
  std::vector<double> g(static_cast<size_t>(U.size()));
  for (int k = 0; k < U.rows(); ++k)
    for (int j = 0; j < 2; ++j) {
      RowMatrixX2 Up = U, Um = U;
      Up(k, j) += h;
      Um(k, j) -= h;
      g[static_cast<size_t>(2 * k + j)] =
          (independentCost(model, o, mpc.terminalWeight(), x0, xr, Up) -
           independentCost(model, o, mpc.terminalWeight(), x0, xr, Um)) /
          (2 * h);
    }
  // the gradient's scale: at zero controls
  const RowMatrixX2 Z = RowMatrixX2::Zero(U.rows(), 2);
  for (int k = 0; k < U.rows(); ++k)
    for (int j = 0; j < 2; ++j) {
      RowMatrixX2 Zp = Z, Zm = Z;
      Zp(k, j) += h;
      Zm(k, j) -= h;
      gmax0 =
          std::max(gmax0, std::abs(independentCost(model, o, mpc.terminalWeight(), x0, xr, Zp) -
                                   independentCost(model, o, mpc.terminalWeight(), x0, xr, Zm)) /
                              (2 * h));
    }
  REQUIRE(gmax0 > 1.0);
  for (int k = 0; k < U.rows(); ++k)
    for (int j = 0; j < 2; ++j) {
      const double gk = g[static_cast<size_t>(2 * k + j)];
      const double u = U(k, j);
      INFO("k = " << k << ", j = " << j << ", u = " << u << ", dJ/du = " << gk);
      REQUIRE(u >= o.u_min[j]);
      REQUIRE(u <= o.u_max[j]);
      if (u == o.u_max[j]) {
        ++active;
        CHECK(gk <= 1e-5 * gmax0);  // a larger u would not lower J
      } else if (u == o.u_min[j]) {
        ++active;
        CHECK(gk >= -1e-5 * gmax0);
      } else {
        ++free;
        CHECK(std::abs(gk) <= 1e-5 * gmax0);
      }
    }
  CHECK(active >= 2);  // the test exercises both kinds
  CHECK(free >= 2);
  // and the optimum is one: each single perturbation into the box raises the cost
  for (int k : {0, 5, 11}) {
    for (int j = 0; j < 2; ++j) {
      RowMatrixX2 Up = U;
      Up(k, j) = std::min(U(k, j) + 0.05, o.u_max[j]);
      RowMatrixX2 Um = U;
      Um(k, j) = std::max(U(k, j) - 0.05, o.u_min[j]);
      CHECK(independentCost(model, o, mpc.terminalWeight(), x0, xr, Up) >= J - 1e-9 * J);
      CHECK(independentCost(model, o, mpc.terminalWeight(), x0, xr, Um) >= J - 1e-9 * J);
    }
  }
}

TEST_CASE("mpc: the terminal weight is the Riccati fixed point at the target", "[mpc]") {
  const CraneModel model;
  MpcOptions o;
  Mpc mpc(model, o, target(1.0, 0.5));
  // P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA with A, B of the step at the target, by
  // central differences of step() (not its sensitivities)
  const State xt = target(1.0, 0.5);
  Mpc::Mat8 A;
  Mpc::Mat82 B;
  SolverOptions so = bdf(1e-12);
  for (int i = 0; i < 8; ++i) {
    State xp = xt, xm = xt;
    xp[i] += 1e-6;
    xm[i] -= 1e-6;
    A.col(i) = (crane3d::step(model, xp, Control::Zero(), o.dt, so).x -
                crane3d::step(model, xm, Control::Zero(), o.dt, so).x) /
               2e-6;
  }
  for (int j = 0; j < 2; ++j) {
    Control up = Control::Zero(), um = Control::Zero();
    up[j] = 1e-4;
    um[j] = -1e-4;
    B.col(j) =
        (crane3d::step(model, xt, up, o.dt, so).x - crane3d::step(model, xt, um, o.dt, so).x) /
        2e-4;
  }
  const Mpc::Mat8& P = mpc.terminalWeight();
  const Mpc::Mat2 S = Mpc::Mat2(o.r.asDiagonal()) + B.transpose() * P * B;
  const Mpc::Mat8 rhs = Mpc::Mat8(o.q.asDiagonal()) + A.transpose() * P * A -
                        A.transpose() * P * B * S.inverse() * B.transpose() * P * A;
  CHECK((rhs - P).norm() <= 1e-4 * P.norm());
  CHECK(P.minCoeff() > -1e12);  // finite
  CHECK(P.llt().info() == Eigen::Success);
}

TEST_CASE("mpc: the filter infers the velocities of a noise-free plant", "[mpc][ekf]") {
  CraneModel model;
  crane3d::Ekf ekf(model, 0.05);
  State x = State::Zero();
  x[0] = 0.2;
  x[3] = 0.05;
  const SolverOptions plant = bdf(1e-10);
  double t = 0;
  State err = State::Zero();
  for (int k = 0; k < 120; ++k) {
    ekf.update(measure(x));
    if (k >= 100) err = err.cwiseMax((ekf.state() - x).cwiseAbs());
    Control u;
    u << 25 * std::sin(2.0 * t), 20 * std::cos(1.3 * t);
    ekf.predict(u);
    x = crane3d::step(model, x, u, 0.05, plant).x;
    t += 0.05;
  }
  INFO("worst error over the last 20 samples: " << err.transpose());
  CHECK(x.segment<2>(4).cwiseAbs().maxCoeff() > 0.05);  // the cart does move
  CHECK(err.segment<2>(0).maxCoeff() < 1e-4);           // positions [m]
  CHECK(err.segment<2>(2).maxCoeff() < 1e-4);           // angles [rad]
  CHECK(err.segment<2>(4).maxCoeff() < 2e-3);           // cart velocities [m/s]
  CHECK(err.segment<2>(6).maxCoeff() < 5e-3);           // rope rates [rad/s]
  CHECK(ekf.resets() == 0);
}

TEST_CASE("mpc: the closed loop reaches the target on the nominal plant", "[mpc]") {
  const CraneModel model;
  MpcOptions o;  // N = 25, dt = 50 ms
  const State xr = target(1.0, 0.5);
  Mpc mpc(model, o, xr);
  const SolverOptions plant = bdf(1e-9);
  State x = State::Zero();
  double t = 0;
  double worst_sway_late = 0;
  for (int k = 0; k < 160; ++k) {  // 8 s
    const Control u = mpc(t, measure(x));
    REQUIRE((u.array() >= o.u_min.array()).all());
    REQUIRE((u.array() <= o.u_max.array()).all());
    x = crane3d::step(model, x, u, o.dt, plant).x;
    t += o.dt;
    if (t > 6.0)
      worst_sway_late = std::max(worst_sway_late, std::max(std::abs(x[2]), std::abs(x[3])));
  }
  CHECK(std::hypot(x[0] - 1.0, x[1] - 0.5) < 0.01);
  CHECK(worst_sway_late < 0.2 * M_PI / 180);
  long fallbacks = 0;
  for (const auto& s : mpc.history()) fallbacks += s.fallback;
  CHECK(fallbacks == 0);
  CHECK(mpc.history().size() == 160);
}

TEST_CASE("mpc: bad settings and measurements are named errors", "[mpc]") {
  const CraneModel model;
  auto refused = [&](auto change, const char* field) {
    MpcOptions o;
    change(o);
    try {
      Mpc m(model, o);
      FAIL("accepted " << field);
    } catch (const crane3d::ControllerSettingError& e) {
      CHECK(e.field().find(field) == 0);
    }
  };
  refused([](MpcOptions& o) { o.dt = 0; }, "dt");
  refused([](MpcOptions& o) { o.dt = -0.05; }, "dt");
  refused([](MpcOptions& o) { o.horizon = 0; }, "horizon");
  refused(
      [](MpcOptions& o) {
        o.u_min[1] = 5;
        o.u_max[1] = 4;
      },
      "u_min[1]");
  refused([](MpcOptions& o) { o.u_max[0] = std::numeric_limits<double>::quiet_NaN(); }, "u_max[0]");
  refused([](MpcOptions& o) { o.r[0] = 0; }, "r[0]");
  refused([](MpcOptions& o) { o.estimator.measurement_std[2] = -1; }, "measurement_std[2]");

  const MpcOptions defaults;
  Mpc mpc(model, defaults, target(0.5, 0));
  Measurement y = Measurement::Zero();
  y[2] = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(mpc(0.0, y), crane3d::InvalidMeasurementError);
  y[2] = 2.0;  // beyond the encoder's pi/2
  try {
    mpc(0.0, y);
    FAIL("accepted beta_x = 2");
  } catch (const crane3d::InvalidMeasurementError& e) {
    CHECK(e.index() == 2);
    CHECK(e.value() == 2.0);
  }
  CHECK(mpc.history().empty());  // nothing was solved
  CHECK_THROWS_AS(mpc.setTarget(target(std::numeric_limits<double>::infinity(), 0)),
                  crane3d::ControllerSettingError);
}

TEST_CASE("mpc: a solve whose rollouts leave the domain falls back to the shifted plan", "[mpc]") {
  const CraneModel model;
  MpcOptions o;
  o.horizon = 10;
  Mpc mpc(model, o, target(0.5, 0.0));
  State x = State::Zero();
  const Control u0 = mpc.solveFromState(0.0, x);
  REQUIRE_FALSE(mpc.history().back().fallback);
  const RowMatrixX2 plan = mpc.plan();
  // the rope nearly horizontal and swinging up fast: every rollout leaves the domain
  State bad = State::Zero();
  bad[2] = 1.5;
  bad[6] = 40.0;
  const Control u1 = mpc.solveFromState(0.05, bad);
  const crane3d::MpcStats s = mpc.history().back();
  CHECK(mpc.lastStats().t == s.t);
  CHECK(s.fallback);
  CHECK(s.failed_trials >= 1);
  CHECK(std::isnan(s.cost));
  CHECK(u1 == plan.row(1).transpose());  // the shifted previous plan's first control
  CHECK(u0.allFinite());
}

TEST_CASE("mpc: the history is a ring of history_capacity entries, oldest first", "[mpc]") {
  const CraneModel model;
  MpcOptions o;
  o.horizon = 5;
  o.history_capacity = 3;
  Mpc mpc(model, o, target(0.2, 0.0));
  const State x = State::Zero();
  for (int k = 0; k < 7; ++k) mpc.solveFromState(0.05 * k, x);
  const std::vector<crane3d::MpcStats> h = mpc.history();
  REQUIRE(h.size() == 3);
  CHECK(mpc.calls() == 7);
  // the last three calls, in the order they were made
  CHECK(h[0].t == 0.05 * 4);
  CHECK(h[1].t == 0.05 * 5);
  CHECK(h[2].t == 0.05 * 6);
  CHECK(mpc.lastStats().t == 0.05 * 6);
  mpc.reset();
  CHECK(mpc.history().empty());
  CHECK(mpc.calls() == 0);

  o.history_capacity = 0;  // nothing kept, the latest call still reported
  Mpc none(model, o, target(0.2, 0.0));
  none.solveFromState(0.25, x);
  CHECK(none.history().empty());
  CHECK(none.lastStats().t == 0.25);
  CHECK(none.calls() == 1);

  o.history_capacity = -1;
  CHECK_THROWS_AS(Mpc(model, o), crane3d::ControllerSettingError);
  o.history_capacity = 2000000;
  CHECK_THROWS_AS(Mpc(model, o), crane3d::ControllerSettingError);
}

TEST_CASE("mpc: the control stays in a box that excludes zero, whatever the trials do", "[mpc]") {
  const CraneModel model;
  MpcOptions o;
  o.horizon = 8;
  o.dt = 0.02;
  o.max_rollouts = 1;
  // a degenerate box far from zero: every trial with it leaves the domain, and the plan
  // must still be a control the box allows
  o.u_min = Control::Constant(1e6);
  o.u_max = Control::Constant(1e6);
  Mpc mpc(model, o, target(0.3, 0.1));
  for (int k = 0; k < 3; ++k) {
    const Control u = mpc(k * o.dt, Measurement::Zero());
    CHECK(u == Control::Constant(1e6));
  }
  o.u_min = Control(5.0, -20.0);  // the box [5, 20] x [-20, -3]: nearest to zero (5, -3)
  o.u_max = Control(20.0, -3.0);
  Mpc shifted(model, o, target(0.3, 0.1));
  CHECK(shifted.plan().row(0).transpose() == Control(5.0, -3.0));
}
