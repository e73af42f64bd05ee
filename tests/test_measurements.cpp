// Sampled-measurement least squares (crane3d/measurements.hpp): residuals against an
// independent trajectory (CVODES at tight tolerance with dense output), the forward-mode
// Jacobians dr/dx0, dr/dp and the adjoint gradient against central differences of the same
// discrete residuals with the steps frozen, the two derivative routes against each other,
// the merged grid, and bad input.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "crane3d/identification/measurements.hpp"
#include "crane3d/sim/scenarios.hpp"
#include "support.hpp"

using namespace testing;
using crane3d::Measurements;
using crane3d::Output;
using crane3d::RowMatrixX2;
using crane3d::RowMatrixX8;
using crane3d::RowMatrixXd;
using crane3d::SolverOptions;

namespace {

const std::vector<Output> kAll = {Output::x_M,    Output::y_M,    Output::xdot_M,
                                  Output::ydot_M, Output::beta_x, Output::beta_y};

// Outputs from a state through the rope-angle relation (4) written out here:
// sin b_x = sin a_x / cos a_y, b_y = a_y.
Eigen::VectorXd outputsRef(const Vec8& x) {
  Eigen::VectorXd y(6);
  y << x[0], x[1], x[4], x[5], std::asin(std::sin(x[2]) / std::cos(x[3])), x[3];
  return y;
}

// Measurement times off the control grid (a 37 ms sensor against 50 ms controls), plus
// t_0, a time a rounding error away from a grid point, and t_N.
Eigen::VectorXd offGridTimes(double T) {
  std::vector<double> t = {0.0};
  for (double s = 0.013; s < T - 1e-9; s += 0.037) t.push_back(s);
  t.push_back(0.5 * T + 1e-13);  // the middle grid point, as a CSV might round it
  std::sort(t.begin(), t.end());
  t.push_back(T);
  Eigen::VectorXd v(static_cast<Eigen::Index>(t.size()));
  for (std::size_t i = 0; i < t.size(); ++i) v[static_cast<Eigen::Index>(i)] = t[i];
  return v;
}

// Noise-free data from an independent integration: CVODES BDF at rtol 1e-12 with its own
// dense output at the measurement times.
RowMatrixXd referenceData(const crane3d::Scenario& sc, const Params& p, const Vec8& x0,
                          const Eigen::VectorXd& tm) {
  SolverOptions o;
  o.method = crane3d::Method::bdf;
  o.rtol = 1e-12;
  o.atol = 1e-14;
  const crane3d::Trajectory tr = crane3d::simulate(CraneModel(p), x0, sc.t_grid, sc.U, o, tm);
  RowMatrixXd y(tm.size(), 6);
  for (Eigen::Index i = 0; i < tm.size(); ++i)
    y.row(i) = outputsRef(tr.x_eval.row(i).transpose()).transpose();
  return y;
}

Params withParam(const Params& p, int i, double v) {
  Params q = p;
  auto vec = q.vector();
  vec[i] = v;
  q.setVector(vec);
  return q;
}

}  // namespace

TEST_CASE("Residuals vanish on data from an independent integration", "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(40, 2.0);
  Vec8 x0 = Vec8::Zero();
  x0[2] = 0.05;
  x0[3] = -0.03;
  const Eigen::VectorXd tm = offGridTimes(2.0);
  const RowMatrixXd y = referenceData(sc, sc.params, x0, tm);
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    SolverOptions o;
    o.method = m;
    o.rtol = 1e-11;
    o.atol = 1e-13;
    const Measurements meas(tm, y, kAll);
    const crane3d::ResidualResult r =
        crane3d::measurementResiduals(CraneModel(sc.params), x0, sc.t_grid, sc.U, meas, o);
    INFO(crane3d::methodName(m));
    CHECK(r.r.rows() == tm.size());
    CHECK(r.r.cwiseAbs().maxCoeff() < 1e-8);
    // the signal itself is far from zero: residuals are small because the states agree
    CHECK(y.col(0).cwiseAbs().maxCoeff() > 0.03);
    CHECK(r.J == Approx(0.5 * r.r.squaredNorm()));
    // a wrong parameter shows: 10% more payload leaves millimetres and tenths of a degree
    const crane3d::ResidualResult rw = crane3d::measurementResiduals(
        CraneModel(withParam(sc.params, crane3d::kMLoad, 1.1)), x0, sc.t_grid, sc.U, meas, o);
    CHECK(rw.r.cwiseAbs().maxCoeff() > 1e-4);
  }
}

TEST_CASE("Weights and subsets of outputs scale and select the residuals", "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  const Eigen::VectorXd tm = Eigen::VectorXd::LinSpaced(11, 0.0, 1.0);
  RowMatrixXd y = referenceData(sc, sc.params, Vec8::Zero(), tm);
  y.array() += 0.01;  // a known offset: every residual is -w * 0.01 up to the model error
  const std::vector<Output> sub = {Output::beta_y, Output::x_M};
  RowMatrixXd ys(tm.size(), 2);
  ys.col(0) = y.col(5);
  ys.col(1) = y.col(0);
  Eigen::VectorXd w(2);
  w << 3.0, 0.5;
  SolverOptions o = sc.options;
  o.method = crane3d::Method::dop853;
  const crane3d::ResidualResult r = crane3d::measurementResiduals(
      CraneModel(sc.params), Vec8::Zero(), sc.t_grid, sc.U, Measurements(tm, ys, sub, w), o, false);
  for (Eigen::Index i = 0; i < tm.size(); ++i) {
    CHECK(r.r(i, 0) == Approx(-0.03).margin(1e-7));
    CHECK(r.r(i, 1) == Approx(-0.005).margin(1e-7));
  }
  CHECK(r.dr_dp.size() == 0);
}

TEST_CASE("dr/dx0 and dr/dp equal central differences of the residuals (steps frozen)",
          "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  Vec8 x0 = Vec8::Zero();
  x0[2] = 0.04;
  x0[6] = -0.1;
  const Eigen::VectorXd tm = offGridTimes(1.0);
  const RowMatrixXd y = referenceData(sc, sc.params, Vec8::Zero(), tm);  // any data will do
  const Measurements meas(tm, y, kAll, Eigen::VectorXd::LinSpaced(6, 1.0, 6.0));
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    const SolverOptions o = fixedSteps(m, m == crane3d::Method::dop853 ? 0.005 : 0.0025);
    auto res = [&](const Params& p, const Vec8& x) {
      return crane3d::measurementResiduals(CraneModel(p), x, sc.t_grid, sc.U, meas, o, false).r;
    };
    const crane3d::ResidualResult r =
        crane3d::measurementResiduals(CraneModel(sc.params), x0, sc.t_grid, sc.U, meas, o);
    CHECK(r.stats.err_test_fails == 0);
    CHECK(res(sc.params, x0) == r.r);  // without the Jacobian: the same pass, bit for bit
    const Eigen::Index n = r.r.size();
    auto flat = [](const RowMatrixXd& a) {
      return Eigen::Map<const Eigen::VectorXd>(a.data(), a.size()).eval();
    };
    double ex = 0, exn = 0;
    for (int i = 0; i < 8; ++i) {
      Vec8 xp = x0, xm = x0;
      xp[i] += 1e-6;
      xm[i] -= 1e-6;
      const Eigen::VectorXd fd = (flat(res(sc.params, xp)) - flat(res(sc.params, xm))) / 2e-6;
      ex = std::max(ex, (fd - r.dr_dx0.col(i)).cwiseAbs().maxCoeff());
      exn = std::max(exn, fd.cwiseAbs().maxCoeff());
    }
    double ep = 0, epn = 0;
    for (int i : {crane3d::kMLoad, crane3d::kRopeLength, crane3d::kCx, crane3d::kCy, crane3d::kFcx,
                  crane3d::kFcy, crane3d::kMBridge}) {
      const double v = sc.params.vector()[i], h = 1e-5 * v;
      const Eigen::VectorXd fd = (flat(res(withParam(sc.params, i, v + h), x0)) -
                                  flat(res(withParam(sc.params, i, v - h), x0))) /
                                 (2 * h);
      const double e = (fd - r.dr_dp.col(i)).cwiseAbs().maxCoeff();
      INFO(crane3d::methodName(m) << " parameter " << i << ": " << e << " of "
                                  << fd.cwiseAbs().maxCoeff());
      CHECK(fd.cwiseAbs().maxCoeff() > 0);
      ep = std::max(ep, e / fd.cwiseAbs().maxCoeff());
      epn = std::max(epn, 1.0);
    }
    CHECK(r.dr_dx0.rows() == n);
    // a subset of the columns is those columns of the full Jacobian
    crane3d::JacobianColumns cols;
    cols.x0 = false;
    cols.params = {crane3d::kFcy, crane3d::kMLoad};
    const crane3d::ResidualResult rs = crane3d::measurementResiduals(
        CraneModel(sc.params), x0, sc.t_grid, sc.U, meas, o, true, cols);
    CHECK(rs.dr_dx0.size() == 0);
    REQUIRE(rs.dr_dp.cols() == 2);
    CHECK((rs.dr_dp.col(0) - r.dr_dp.col(crane3d::kFcy)).cwiseAbs().maxCoeff() <=
          1e-13 * r.dr_dp.col(crane3d::kFcy).cwiseAbs().maxCoeff());
    CHECK((rs.dr_dp.col(1) - r.dr_dp.col(crane3d::kMLoad)).cwiseAbs().maxCoeff() <=
          1e-13 * r.dr_dp.col(crane3d::kMLoad).cwiseAbs().maxCoeff());
    CHECK(rs.r == r.r);
    INFO(crane3d::methodName(m) << ": dr/dx0 " << ex / exn << ", dr/dp " << ep);
    CHECK(ex <= 1e-7 * exn);
    CHECK(ep <= 1e-6);
  }
}

TEST_CASE("The adjoint gradient equals J_r^T r and central differences of J", "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  Vec8 x0 = Vec8::Zero();
  x0[3] = 0.03;
  const Eigen::VectorXd tm = offGridTimes(1.0);
  RowMatrixXd y = referenceData(sc, sc.params, Vec8::Zero(), tm);
  y.array() += 0.002;
  Eigen::VectorXd w(6);
  w << 100, 100, 10, 10, 50, 50;
  const Measurements meas(tm, y, kAll, w);
  const CraneModel model(sc.params);
  SECTION("adaptive steps: the two derivative routes of the same discrete r agree") {
    for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
      SolverOptions o = sc.options;
      o.method = m;
      const crane3d::ResidualResult r =
          crane3d::measurementResiduals(model, x0, sc.t_grid, sc.U, meas, o);
      const crane3d::CostGradient g =
          crane3d::measurementCostGradient(model, x0, sc.t_grid, sc.U, meas, o);
      CHECK(g.J == r.J);  // the same forward pass
      const Eigen::Map<const Eigen::VectorXd> rf(r.r.data(), r.r.size());
      const Vec8 gx = r.dr_dx0.transpose() * rf;
      const Eigen::VectorXd gp = r.dr_dp.transpose() * rf;
      INFO(crane3d::methodName(m));
      CHECK((gx - g.dJ_dx0).norm() <= 1e-10 * gx.norm());
      CHECK((gp - g.dJ_dp).norm() <= 1e-10 * gp.norm());
      CHECK(gx.norm() > 0);
      // grid states are those of the forward pass: x at t_N equals the last residual's
      CHECK((g.x.row(20) - r.x.row(r.x.rows() - 1)).norm() == 0.0);
    }
  }
  SECTION("fixed steps: dJ/dU against central differences") {
    const SolverOptions o = fixedSteps(crane3d::Method::dop853, 0.005);
    const crane3d::CostGradient g =
        crane3d::measurementCostGradient(model, x0, sc.t_grid, sc.U, meas, o);
    double e = 0, en = 0;
    for (int k = 0; k < 20; ++k)
      for (int j = 0; j < 2; ++j) {
        RowMatrixX2 Up = sc.U, Um = sc.U;
        Up(k, j) += 1e-4;
        Um(k, j) -= 1e-4;
        const double fd =
            (crane3d::measurementResiduals(model, x0, sc.t_grid, Up, meas, o, false).J -
             crane3d::measurementResiduals(model, x0, sc.t_grid, Um, meas, o, false).J) /
            2e-4;
        e = std::max(e, std::abs(fd - g.dJ_dU(k, j)));
        en = std::max(en, std::abs(fd));
      }
    INFO("dJ/dU deviation " << e / en);
    CHECK(en > 0);
    CHECK(e <= 1e-7 * en);
  }
}

TEST_CASE("CVODES forward sensitivities give the residuals and Jacobian of the explicit scheme",
          "[measurements]") {
  // two independent algorithms (BDF with its sensitivity equations, DOP853's forward mode)
  // on the same problem at tight tolerances
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  Vec8 x0 = Vec8::Zero();
  x0[2] = 0.04;
  const Eigen::VectorXd tm = offGridTimes(1.0);
  RowMatrixXd y = referenceData(sc, sc.params, Vec8::Zero(), tm);
  y.array() += 0.001;
  const Measurements meas(tm, y, kAll, Eigen::VectorXd::LinSpaced(6, 1.0, 6.0));
  crane3d::JacobianColumns cols;
  cols.params = {crane3d::kMLoad, crane3d::kRopeLength, crane3d::kCx, crane3d::kFcy};
  for (auto m : {crane3d::Method::bdf, crane3d::Method::adams}) {
    SolverOptions ob, o8;
    ob.method = m;
    o8.method = crane3d::Method::dop853;
    ob.rtol = o8.rtol = 1e-11;
    ob.atol = o8.atol = 1e-13;
    const CraneModel model(sc.params);
    const crane3d::ResidualResult rb =
        crane3d::measurementResiduals(model, x0, sc.t_grid, sc.U, meas, ob, true, cols);
    const crane3d::ResidualResult r8 =
        crane3d::measurementResiduals(model, x0, sc.t_grid, sc.U, meas, o8, true, cols);
    INFO(crane3d::methodName(m) << ": r " << relErr(rb.r, r8.r) << ", dr/dx0 "
                                << relErr(rb.dr_dx0, r8.dr_dx0) << ", dr/dp "
                                << relErr(rb.dr_dp, r8.dr_dp));
    CHECK(relErr(rb.r, r8.r) < 1e-7);
    CHECK(relErr(rb.dr_dx0, r8.dr_dx0) < 1e-6);
    CHECK(relErr(rb.dr_dp, r8.dr_dp) < 1e-6);
    CHECK(rb.dr_dp.cols() == 4);
    CHECK(rb.stats.steps > 0);
    // the gradient by the adjoint is the explicit methods' only
    CHECK_THROWS_WITH(crane3d::measurementCostGradient(model, x0, sc.t_grid, sc.U, meas, ob),
                      Catch::Matchers::Contains("dop853 or dopri5"));
  }
}

TEST_CASE("Measurement times on the grid, between grid points and at its ends", "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  // samples at every grid point give the trajectory of simulate (same grid, same steps)
  const Measurements on(sc.t_grid, RowMatrixXd::Zero(21, 6), kAll);
  SolverOptions o = sc.options;
  o.method = crane3d::Method::dop853;
  const crane3d::ResidualResult r =
      crane3d::measurementResiduals(CraneModel(sc.params), Vec8::Zero(), sc.t_grid, sc.U, on, o);
  const crane3d::Trajectory tr =
      crane3d::simulate(CraneModel(sc.params), Vec8::Zero(), sc.t_grid, sc.U, o);
  CHECK((r.x - tr.x).cwiseAbs().maxCoeff() == 0.0);
  // extra samples between the grid points split intervals without changing the result
  // beyond the tolerance
  const Eigen::VectorXd tm = Eigen::VectorXd::LinSpaced(201, 0.0, 1.0);
  const crane3d::ResidualResult rf =
      crane3d::measurementResiduals(CraneModel(sc.params), Vec8::Zero(), sc.t_grid, sc.U,
                                    Measurements(tm, RowMatrixXd::Zero(201, 6), kAll), o);
  for (int k = 0; k <= 20; ++k) CHECK((rf.x.row(10 * k) - tr.x.row(k)).norm() < 1e-7);
}

TEST_CASE("Bad measurement input is a named std::invalid_argument", "[measurements]") {
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  const CraneModel model(sc.params);
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(5, 0.0, 1.0);
  const RowMatrixXd y = RowMatrixXd::Zero(5, 2);
  const std::vector<Output> two = {Output::x_M, Output::beta_x};
  using Catch::Matchers::Contains;
  Eigen::VectorXd tb = t;
  tb[3] = tb[2];
  CHECK_THROWS_WITH(Measurements(tb, y, two), Contains("strictly increasing") && Contains("t[3]"));
  RowMatrixXd yn = y;
  yn(2, 1) = std::nan("");
  CHECK_THROWS_WITH(Measurements(t, yn, two), Contains("y[2, 1] (beta_x)"));
  CHECK_THROWS_WITH(Measurements(t, RowMatrixXd::Zero(4, 2), two), Contains("shape (4, 2)"));
  CHECK_THROWS_WITH(Measurements(t, y, {Output::x_M, Output::x_M}), Contains("twice"));
  CHECK_THROWS_WITH(Measurements(t, y, two, Eigen::Vector2d(1.0, -1.0)), Contains("weights[1]"));
  CHECK_THROWS_WITH(Measurements(Eigen::VectorXd(), RowMatrixXd(), two), Contains("no samples"));
  CHECK_THROWS_WITH(crane3d::outputFromName("alpha_x"), Contains("unknown output 'alpha_x'"));
  CHECK(crane3d::outputFromName("beta_y") == Output::beta_y);
  // outside the horizon, and an implicit method
  const Measurements late(Eigen::VectorXd::LinSpaced(5, 0.5, 1.5), y, two);
  CHECK_THROWS_WITH(crane3d::measurementResiduals(model, Vec8::Zero(), sc.t_grid, sc.U, late),
                    Contains("outside the controls' grid"));
  SolverOptions bdf;
  bdf.method = crane3d::Method::bdf;
  CHECK_THROWS_WITH(crane3d::measurementCostGradient(model, Vec8::Zero(), sc.t_grid, sc.U,
                                                     Measurements(t, y, two), bdf),
                    Contains("dop853 or dopri5"));
  // a run that leaves the domain is the integrator's error
  RowMatrixX2 U = sc.U;
  U.setConstant(1e5);
  SolverOptions o = sc.options;
  o.method = crane3d::Method::dop853;
  CHECK_THROWS_AS(
      crane3d::measurementResiduals(model, Vec8::Zero(), sc.t_grid, U, Measurements(t, y, two), o),
      crane3d::SolverError);
}

TEST_CASE("CVODES sensitivities free everything, also when the run fails",
          "[measurements][memcheck]") {
  // valgrind runs the [memcheck] cases in CI: the sensitivity vectors and CVODES' own
  // sensitivity memory on the normal path and on the exception path
  crane3d::Scenario sc = crane3d::transferScenario(4, 0.2);
  const CraneModel model(sc.params);
  SolverOptions o;
  o.method = crane3d::Method::bdf;
  const crane3d::erk::StepResult r = crane3d::step(model, Vec8::Zero(), Vec2(5.0, 1.0), 0.05, o,
                                                   crane3d::erk::StepSensitivity::all);
  CHECK(r.dx_du.norm() > 0);
  const Eigen::VectorXd tm = Eigen::VectorXd::LinSpaced(5, 0.0, 0.2);
  const Measurements meas(tm, RowMatrixXd::Zero(5, 2), {Output::x_M, Output::beta_x});
  CHECK(crane3d::measurementResiduals(model, Vec8::Zero(), sc.t_grid, sc.U, meas, o).dr_dp.cols() ==
        crane3d::kNp);
  RowMatrixX2 U = sc.U;
  U.setConstant(1e5);
  CHECK_THROWS_AS(crane3d::measurementResiduals(model, Vec8::Zero(), sc.t_grid, U, meas, o),
                  crane3d::SolverError);
}
