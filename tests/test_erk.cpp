// The explicit Runge-Kutta back end: its tableaus against the order conditions, its
// orders of convergence (and of its dense output) on oscillators with a closed-form
// solution, its discrete adjoint against central differences of the same discrete J
// with the steps frozen, the memory-bounded tape, and its failures.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "crane3d/sim/erk/integrator.hpp"
#include "crane3d/sim/scenarios.hpp"
#include "support.hpp"

using namespace testing;
using crane3d::RowMatrixX2;
using crane3d::RowMatrixX8;
using crane3d::SolverOptions;
using crane3d::erk::Dop853Tableau;
using crane3d::erk::Dopri5Tableau;

namespace {

// ---- order conditions ------------------------------------------------------------------
// For an explicit method with b = a[S]: the row sums give c, and the bushy-tree and
// tall-tree conditions up to the order are sum b c^(q-1) = 1/q and
// sum b_i a_ij c_j^(q-2) = 1/(q (q-1)). Both families fail for a single wrong digit.
template <class Tab, int R>
void checkOrderConditions(const double (&c)[R], const double (&a)[R][R]) {
  constexpr int S = Tab::kStages;
  for (int i = 0; i < R; ++i) {
    double row = 0;
    for (int j = 0; j < R; ++j) row += a[i][j];
    INFO(Tab::kName << " row " << i);
    CHECK(row == Approx(c[i]).margin(1e-14));
  }
  for (int q = 1; q <= Tab::kOrder; ++q) {
    double s = 0;
    for (int i = 0; i < S; ++i) s += a[S][i] * std::pow(c[i], q - 1);
    INFO(Tab::kName << " quadrature condition q = " << q);
    CHECK(s == Approx(1.0 / q).epsilon(1e-13));
  }
  for (int q = 2; q <= Tab::kOrder; ++q) {
    double s = 0;
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < i; ++j) s += a[S][i] * a[i][j] * std::pow(c[j], q - 2);
    INFO(Tab::kName << " tree condition q = " << q);
    CHECK(s == Approx(1.0 / (q * (q - 1))).epsilon(1e-12));
  }
}

// ---- a model with a closed-form solution -------------------------------------------------
// Four undamped oscillators p_i'' = -w_i^2 p_i (+ u on the first two), in the interface
// the integrator expects of a model. Independent of the crane code.
struct OscData {
  Vec8 f = Vec8::Zero();
  Mat8 df_dx = Mat8::Zero();
  Eigen::Matrix<double, 8, 2> df_du = Eigen::Matrix<double, 8, 2>::Zero();
};

struct Oscillators {
  // the sizes the explicit back end reads (model/concept.hpp); the rest of the concept is
  // not needed by erk::simulate
  static constexpr int nx = 8, nu = 2, np = crane3d::kNp;
  using Data = OscData;
  Vec8 w2 = (Vec8() << 1.0, 4.0, 9.0, 0.25, 0, 0, 0, 0).finished();
  template <class X, class U>
  void calc(Data& d, const X& x, const U& u) const {
    for (int i = 0; i < 4; ++i) {
      d.f[i] = x[4 + i];
      d.f[4 + i] = -w2[i] * x[i] + (i < 2 ? u[i] : 0.0);
    }
  }
  template <class X, class U>
  void calcDiff(Data& d, const X&, const U&) const {
    d.df_dx.setZero();
    for (int i = 0; i < 4; ++i) {
      d.df_dx(i, 4 + i) = 1;
      d.df_dx(4 + i, i) = -w2[i];
    }
    d.df_du.setZero();
    d.df_du(4, 0) = d.df_du(5, 1) = 1;
  }
  template <class X, class U>
  crane3d::DomainStatus tryCalc(Data& d, const X& x, const U& u) const {
    calc(d, x, u);
    return {};
  }
  template <class L, class G, class O>
  void adjointRhs(const Data& d, const L& lam, const G& gx, O& out) const {
    out = -(d.df_dx.transpose() * lam) - gx;
  }
  template <class L, class G>
  Vec2 controlGradientDensity(const Data& d, const L& lam, const G& gu) const {
    return d.df_du.transpose() * lam + gu;
  }
  template <class X, class U, class L>
  Eigen::Matrix<double, crane3d::kNp, 1> paramGradientDensity(const Data&, const X&, const U&,
                                                              const L&) const {
    return Eigen::Matrix<double, crane3d::kNp, 1>::Zero();
  }
};

Vec8 oscExact(const Oscillators& m, const Vec8& x0, double t) {
  Vec8 x;
  for (int i = 0; i < 4; ++i) {
    const double w = std::sqrt(m.w2[i]);
    x[i] = x0[i] * std::cos(w * t) + x0[4 + i] / w * std::sin(w * t);
    x[4 + i] = -x0[i] * w * std::sin(w * t) + x0[4 + i] * std::cos(w * t);
  }
  return x;
}

template <class Tab>
double oscError(int steps_per_interval, double* dense_err) {
  const Oscillators m;
  const Vec8 x0 = (Vec8() << 1.0, -0.5, 0.2, 2.0, 0.3, 1.0, -0.4, 0.1).finished();
  const int N = 4;
  const double T = 2.0, h = T / N / steps_per_interval;
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N + 1, 0.0, T);
  const RowMatrixX2 U = RowMatrixX2::Zero(N, 2);
  Eigen::VectorXd te(3);
  te << 0.5 * h, 0.77, T - 0.3 * h;  // inside steps, not on them
  const crane3d::Trajectory tr =
      crane3d::erk::simulate<Tab>(m, x0, t, U, fixedSteps(crane3d::Method::dop853, h), te);
  CHECK(tr.stats.steps == N * steps_per_interval);
  CHECK(tr.stats.err_test_fails == 0);
  double err = 0, derr = 0;
  for (int k = 0; k <= N; ++k)
    err = std::max(err, (tr.x.row(k).transpose() - oscExact(m, x0, t[k])).cwiseAbs().maxCoeff());
  for (int e = 0; e < te.size(); ++e)
    derr = std::max(derr,
                    (tr.x_eval.row(e).transpose() - oscExact(m, x0, te[e])).cwiseAbs().maxCoeff());
  *dense_err = derr;
  return err;
}

template <class Tab>
void checkConvergenceOrder(int n0, double dense_order) {
  // halving h divides the error by 2^p; the observed order is within 0.3 of p
  double d1 = 0, d2 = 0;
  const double e1 = oscError<Tab>(n0, &d1), e2 = oscError<Tab>(2 * n0, &d2);
  const double p = std::log2(e1 / e2), pd = std::log2(d1 / d2);
  INFO(Tab::kName << ": errors " << e1 << " -> " << e2 << " (order " << p << "), dense " << d1
                  << " -> " << d2 << " (order " << pd << ")");
  CHECK(e2 < 1e-6);
  CHECK(std::abs(p - Tab::kOrder) < 0.3);
  CHECK(pd > dense_order - 0.3);
}

}  // namespace

TEST_CASE("The tableaus satisfy the order conditions", "[erk]") {
  checkOrderConditions<Dopri5Tableau>(Dopri5Tableau::c, Dopri5Tableau::a);
  checkOrderConditions<Dop853Tableau>(Dop853Tableau::c, Dop853Tableau::a);
  // embedded estimates: differences of two consistent solutions, so they sum to zero
  double s = 0, s5 = 0, s3 = 0;
  for (double e : Dopri5Tableau::e) s += e;
  for (double e : Dop853Tableau::e5) s5 += e;
  for (double e : Dop853Tableau::e3) s3 += e;
  CHECK(std::abs(s) < 1e-15);
  CHECK(std::abs(s5) < 1e-14);
  CHECK(std::abs(s3) < 1e-14);
}

TEST_CASE("Orders of convergence on a problem with a closed-form solution", "[erk]") {
  // DOPRI5 is order 5 with a 4th-order dense output, DOP853 order 8 with a 7th-order one
  checkConvergenceOrder<Dopri5Tableau>(8, 4.0);
  checkConvergenceOrder<Dop853Tableau>(2, 7.0);
}

TEST_CASE("Discrete adjoint equals central differences of the same discrete J", "[erk]") {
  // Fixed steps freeze the step sequence, so J(U, x0, p) is one smooth function: its
  // derivative and the adjoint must agree to the differencing error (steps 1e-4 N, 1e-6,
  // 1e-5 relative; O(step^2) below 1e-8 relative).
  crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  const CraneModel model(sc.params);
  // h |lambda| stays inside each method's stability region (|lambda| ~ 720 1/s here)
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    const SolverOptions o = fixedSteps(m, m == crane3d::Method::dop853 ? 0.05 / 10 : 0.05 / 20);
    const crane3d::CostGradient g =
        crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
    CHECK(g.forward.err_test_fails == 0);
    auto J = [&](const CraneModel& mm, const Vec8& x0, const RowMatrixX2& U) {
      return crane3d::evaluateCost(mm, x0, sc.t_grid, U, sc.cost, o).J;
    };
    CHECK(J(model, sc.x0, sc.U) == g.J);  // the same pass, bit for bit
    double du = 0, dun = 0;
    for (int k = 0; k < 20; ++k)
      for (int j = 0; j < 2; ++j) {
        RowMatrixX2 Up = sc.U, Um = sc.U;
        Up(k, j) += 1e-4;
        Um(k, j) -= 1e-4;
        const double fd = (J(model, sc.x0, Up) - J(model, sc.x0, Um)) / 2e-4;
        du = std::max(du, std::abs(fd - g.dJ_dU(k, j)));
        dun = std::max(dun, std::abs(fd));
      }
    Vec8 x0 = sc.x0;
    x0[2] = 0.05;  // off the rest state, so that every entry of dJ/dx0 matters
    const crane3d::CostGradient gx = crane3d::costGradient(model, x0, sc.t_grid, sc.U, sc.cost, o);
    double dx = 0, dxn = 0;
    for (int i = 0; i < 8; ++i) {
      Vec8 xp = x0, xm = x0;
      xp[i] += 1e-6;
      xm[i] -= 1e-6;
      const double fd = (J(model, xp, sc.U) - J(model, xm, sc.U)) / 2e-6;
      dx = std::max(dx, std::abs(fd - gx.dJ_dx0[i]));
      dxn = std::max(dxn, std::abs(fd));
    }
    double dp = 0, dpn = 0;
    for (int i :
         {crane3d::kMCart, crane3d::kMLoad, crane3d::kRopeLength, crane3d::kCx, crane3d::kFcy}) {
      const double v = sc.params.vector()[i], h = 1e-5 * v;
      Params pp = sc.params, pm = sc.params;
      auto vp = pp.vector(), vm = pm.vector();
      vp[i] += h;
      vm[i] -= h;
      pp.setVector(vp);
      pm.setVector(vm);
      const double fd = (J(CraneModel(pp), sc.x0, sc.U) - J(CraneModel(pm), sc.x0, sc.U)) / (2 * h);
      dp = std::max(dp, std::abs(fd - g.dJ_dp[i]));
      dpn = std::max(dpn, std::abs(fd));
    }
    INFO(crane3d::methodName(m) << ": max deviation dJ/dU " << du / dun << ", dJ/dx0 " << dx / dxn
                                << ", dJ/dp " << dp / dpn << " (relative to the largest entry)");
    CHECK(du <= 1e-7 * dun);
    CHECK(dx <= 1e-7 * dxn);
    CHECK(dp <= 1e-7 * dpn);
  }
}

TEST_CASE("ERK agrees with CVODES on transfer at tight tolerance", "[erk]") {
  // independent algorithms (BDF with its continuous adjoint vs Runge-Kutta with a discrete
  // one): J to 1e-9 relative, gradients to 1e-7 norm-wise
  const crane3d::Scenario sc = crane3d::transferScenario();
  const CraneModel model(sc.params);
  SolverOptions ref = sc.options;
  ref.rtol = 1e-12;
  ref.atol = 1e-14;
  const crane3d::CostGradient gr =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, ref);
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    SolverOptions o = sc.options;
    o.method = m;
    o.rtol = 1e-11;
    o.atol = 1e-13;
    const crane3d::CostGradient g =
        crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
    INFO(crane3d::methodName(m) << ": J " << g.J << " vs " << gr.J);
    CHECK(std::abs(g.J - gr.J) <= 1e-9 * gr.J);
    CHECK((g.dJ_dU - gr.dJ_dU).norm() <= 1e-7 * gr.dJ_dU.norm());
    CHECK((g.dJ_dx0 - gr.dJ_dx0).norm() <= 1e-7 * gr.dJ_dx0.norm());
    CHECK((g.dJ_dp - gr.dJ_dp).norm() <= 1e-7 * gr.dJ_dp.norm());
    // the trajectory too, and the dense output
    Eigen::VectorXd te = Eigen::VectorXd::LinSpaced(37, 0.013, 4.99);
    SolverOptions os = o, rs = ref;
    const crane3d::Trajectory a = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, os, te);
    const crane3d::Trajectory b = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, rs, te);
    CHECK((a.x - b.x).cwiseAbs().maxCoeff() < 1e-9);
    CHECK((a.x_eval - b.x_eval).cwiseAbs().maxCoeff() < 1e-9);
  }
}

TEST_CASE("The tape under a memory limit: blocks rebuilt give the same gradient", "[erk]") {
  // N = 10,000 intervals; a limit that holds the interval starts but only a fraction of
  // the tape forces the block-wise rebuild, which repeats the same steps bit for bit.
  const crane3d::Scenario sc = crane3d::transferScenario(10000, 5.0);
  const CraneModel model(sc.params);
  SolverOptions o = sc.options;
  o.method = crane3d::Method::dop853;
  const crane3d::CostGradient full =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  CHECK(full.forward.recomputed_steps == 0);
  const double tape_bytes =
      static_cast<double>(full.forward.steps) * sizeof(crane3d::erk::StepRecord);
  const double fixed = crane3d::detail::baseGradientBytes(10000) +
                       10000.0 * (sizeof(crane3d::erk::Checkpoint) + sizeof(long));
  o.memory_limit = fixed + 0.1 * tape_bytes;
  const crane3d::CostGradient blocked =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  CHECK(blocked.forward.recomputed_steps == full.forward.steps);
  CHECK(blocked.J == full.J);
  CHECK(blocked.dJ_dU == full.dJ_dU);
  CHECK(blocked.dJ_dx0 == full.dJ_dx0);
  CHECK(blocked.dJ_dp == full.dJ_dp);
  // a limit that holds the tape but the stage values of its first steps only: the backward
  // pass evaluates the other stages in full, which gives the same numbers
  using In = crane3d::erk::Integrator<crane3d::erk::Dop853Tableau, CraneModel>;
  o.memory_limit = fixed + 0.5 * static_cast<double>(full.forward.steps) * In::kRecordBytes;
  const crane3d::CostGradient tape_only =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  CHECK(tape_only.forward.recomputed_steps == 0);
  CHECK(tape_only.dJ_dU == full.dJ_dU);
  CHECK(tape_only.dJ_dx0 == full.dJ_dx0);
  CHECK(tape_only.dJ_dp == full.dJ_dp);
  // a limit below the interval starts is refused before integrating
  o.memory_limit = 0.5 * fixed;
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                  crane3d::MemoryLimitError);
  CHECK_THROWS_WITH(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                    Catch::Contains("memory_limit"));
}

TEST_CASE("ERK failures are the typed errors, and a stiff problem names BDF", "[erk][memcheck]") {
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    SolverOptions o = sc.options;
    o.method = m;
    // swung towards the horizontal rope: stopped at the margin, not crept towards
    RowMatrixX2 U = sc.U;
    U.col(1).setConstant(400.0);
    try {
      crane3d::simulate(model, sc.x0, sc.t_grid, U, o);
      FAIL("no domain error");
    } catch (const crane3d::IntegrationDomainError& e) {
      CHECK(e.status().condition == crane3d::DomainCondition::rope_horizontal);
      CHECK(e.time() > 0.0);
      CHECK(e.time() < 0.5);
    }
    CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, U, sc.cost, o),
                    crane3d::IntegrationDomainError);
    // step budget
    o.max_steps = 5;
    try {
      crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
      FAIL("no step-limit error");
    } catch (const crane3d::SolverError& e) {
      CHECK(e.flagName() == "ERK_TOO_MUCH_WORK");
      CHECK(e.time() > 0.0);
    }
    // stiff friction: v_eps = 1e-5 puts an eigenvalue near -fc / (v_eps C1) ~ -1.5e5
    Params stiff = sc.params;
    stiff.v_eps = 1e-5;
    const CraneModel sm(stiff);
    o.max_steps = 3000;
    try {
      crane3d::simulate(sm, sc.x0, sc.t_grid, sc.U, o);
      FAIL("the stiff problem fitted the step budget");
    } catch (const crane3d::SolverError& e) {
      CHECK_THAT(e.what(), Catch::Contains("stiff") && Catch::Contains("bdf"));
    }
    SolverOptions bdf = sc.options;
    bdf.max_steps = 3000;
    CHECK(crane3d::simulate(sm, sc.x0, sc.t_grid, sc.U, bdf).x.allFinite());
    // bad options name the field
    o = sc.options;
    o.method = m;
    o.restart_factor = 0;
    CHECK_THROWS_WITH(crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o),
                      Catch::Contains("restart_factor"));
    o.restart_factor = 0.15;
    o.max_steps = 0;
    CHECK_THROWS_WITH(crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o),
                      Catch::Contains("max_steps"));
  }
  CHECK_THROWS_WITH(crane3d::methodFromName("rk4"), Catch::Contains("dop853"));
}

TEST_CASE("CVODES: the horizontal margin ends a swing-up early", "[cvodes]") {
  // before the margin, BDF crept towards the singular rope with ~1e6 tiny steps until
  // CV_TOO_MUCH_WORK; now it must stop within a few hundred steps
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  RowMatrixX2 U = sc.U;
  U.col(1).setConstant(400.0);
  for (auto m : {crane3d::Method::bdf, crane3d::Method::adams}) {
    SolverOptions o = sc.options;
    o.method = m;
    o.max_steps = 20000;
    try {
      crane3d::simulate(model, sc.x0, sc.t_grid, U, o);
      FAIL("no domain error");
    } catch (const crane3d::IntegrationDomainError& e) {
      CHECK(e.status().condition == crane3d::DomainCondition::rope_horizontal);
    }
  }
}

TEST_CASE("step: x+ and its sensitivities against central differences", "[erk]") {
  // Fixed steps make Phi one smooth map, so the forward-mode sensitivities must equal its
  // central differences (steps 1e-6 on x, 1e-4 N on u, 1e-6 relative on p); with adaptive
  // steps x+ equals the simulation over the same interval bit for bit.
  const CraneModel model;
  Vec8 x;
  x << 0.1, -0.2, 0.08, -0.05, 0.3, -0.1, 0.2, 0.4;
  const Vec2 u(6.0, -4.0);
  const double dt = 0.02;
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5}) {
    const SolverOptions o = fixedSteps(m, dt / (m == crane3d::Method::dop853 ? 4 : 8));
    const auto r = crane3d::step(model, x, u, dt, o, crane3d::erk::StepSensitivity::all);
    auto phi = [&](const CraneModel& mm, const Vec8& xx, const Vec2& uu) {
      return crane3d::step(mm, xx, uu, dt, o).x;
    };
    CHECK(phi(model, x, u) == r.x);
    Mat8 fdx;
    for (int i = 0; i < 8; ++i) {
      Vec8 xp = x, xm = x;
      xp[i] += 1e-6;
      xm[i] -= 1e-6;
      fdx.col(i) = (phi(model, xp, u) - phi(model, xm, u)) / 2e-6;
    }
    Eigen::Matrix<double, 8, 2> fdu;
    for (int j = 0; j < 2; ++j) {
      Vec2 up = u, um = u;
      up[j] += 1e-4;
      um[j] -= 1e-4;
      fdu.col(j) = (phi(model, x, up) - phi(model, x, um)) / 2e-4;
    }
    Eigen::Matrix<double, 8, crane3d::kNp> fdp = Eigen::Matrix<double, 8, crane3d::kNp>::Zero();
    for (int i = 0; i < crane3d::kGainX; ++i) {
      const Params p0 = model.params();
      const double h = 1e-6 * p0.vector()[i];
      Params pp = p0, pm = p0;
      auto vp = pp.vector(), vm = pm.vector();
      vp[i] += h;
      vm[i] -= h;
      pp.setVector(vp);
      pm.setVector(vm);
      fdp.col(i) = (phi(CraneModel(pp), x, u) - phi(CraneModel(pm), x, u)) / (2 * h);
    }
    INFO(crane3d::methodName(m) << ": dx+/dx " << relErr(r.dx_dx, fdx) << ", dx+/du "
                                << relErr(r.dx_du, fdu) << ", dx+/dp " << relErr(r.dx_dp, fdp));
    CHECK(relErr(r.dx_dx, fdx) < 1e-8);
    CHECK(relErr(r.dx_du, fdu) < 1e-8);
    CHECK(relErr(r.dx_dp, fdp) < 1e-7);
    // adaptive: x+ is the simulation's x(dt) bit for bit, and at rtol 1e-12 the
    // sensitivities match central differences of the adaptive map (whose step sequence
    // may change under a perturbation: differencing noise ~1e-12 / 1e-6)
    SolverOptions a;
    a.method = m;
    a.rtol = 1e-12;
    a.atol = 1e-14;
    const auto ra = crane3d::step(model, x, u, dt, a, crane3d::erk::StepSensitivity::state_control);
    Eigen::VectorXd t(2);
    t << 0.0, dt;
    const crane3d::Trajectory tr = crane3d::simulate(model, x, t, RowMatrixX2(u.transpose()), a);
    CHECK(ra.x == tr.x.row(1).transpose());
    Mat8 fdxa;
    for (int i = 0; i < 8; ++i) {
      Vec8 xp = x, xm = x;
      xp[i] += 1e-6;
      xm[i] -= 1e-6;
      fdxa.col(i) =
          (crane3d::step(model, xp, u, dt, a).x - crane3d::step(model, xm, u, dt, a).x) / 2e-6;
    }
    INFO("adaptive: dx+/dx " << relErr(ra.dx_dx, fdxa));
    CHECK(relErr(ra.dx_dx, fdxa) < 1e-5);
  }
  SolverOptions bdf;
  // BDF: x+ and its CVODES forward sensitivities, an independent algorithm; at tight
  // tolerances they agree with DOP853's forward mode
  SolverOptions tight = bdf, tight853 = bdf;
  tight.rtol = tight853.rtol = 1e-12;
  tight.atol = tight853.atol = 1e-14;
  tight853.method = crane3d::Method::dop853;
  const auto all = crane3d::erk::StepSensitivity::all;
  const crane3d::erk::StepResult rb = crane3d::step(model, x, u, dt, tight, all);
  const crane3d::erk::StepResult r8 = crane3d::step(model, x, u, dt, tight853, all);
  INFO("BDF vs DOP853: x+ " << relErr(rb.x, r8.x) << ", dx+/dx " << relErr(rb.dx_dx, r8.dx_dx)
                            << ", dx+/du " << relErr(rb.dx_du, r8.dx_du) << ", dx+/dp "
                            << relErr(rb.dx_dp, r8.dx_dp));
  CHECK(relErr(rb.x, r8.x) < 1e-9);
  CHECK(relErr(rb.dx_dx, r8.dx_dx) < 1e-7);
  CHECK(relErr(rb.dx_du, r8.dx_du) < 1e-7);
  CHECK(relErr(rb.dx_dp, r8.dx_dp) < 1e-7);
  CHECK(rb.dx_du.norm() > 0);
  CHECK(rb.dx_dp.col(crane3d::kMLoad).norm() > 0);
  // without sensitivities the same x+, with state_control no dx+/dp
  CHECK((crane3d::step(model, x, u, dt, tight).x - rb.x).norm() <= 1e-9 * rb.x.norm());
  CHECK(crane3d::step(model, x, u, dt, bdf, crane3d::erk::StepSensitivity::state_control)
            .dx_dp.norm() == 0.0);
  CHECK_THROWS_WITH(crane3d::step(model, x, u, -1.0, bdf), Catch::Contains("dt"));
  Vec8 bad = x;
  bad[3] = 2.0;
  CHECK_THROWS_AS(crane3d::step(model, bad, u, dt, bdf), crane3d::DomainError);
}

TEST_CASE("A Stepper reused along a trajectory repeats step() bit for bit", "[erk]") {
  // step() builds a fresh workspace per call, the Stepper one for all calls: what the
  // integrator leaves behind (rotated stage workspaces, the last stages, the statistics)
  // must not reach the next call, through an error either
  const CraneModel model;
  const double dt = 0.02;
  for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5, crane3d::Method::bdf}) {
    INFO(crane3d::methodName(m));
    SolverOptions o;
    o.method = m;
    o.rtol = 1e-7;
    o.atol = 1e-9;
    for (auto which :
         {crane3d::erk::StepSensitivity::none, crane3d::erk::StepSensitivity::state_control,
          crane3d::erk::StepSensitivity::all}) {
      crane3d::Stepper stepper(model, dt, o, which);
      Vec8 x = Vec8::Zero();
      Vec8 bad = x;
      bad[2] = 2.0;  // beyond pi/2
      for (int k = 0; k < 40; ++k) {
        const Vec2 u(25.0 * std::sin(0.3 * k), -18.0 * std::cos(0.2 * k));
        if (k == 17) CHECK_THROWS_AS(stepper(bad, u), crane3d::DomainError);
        const crane3d::erk::StepResult a = stepper(x, u);
        const crane3d::erk::StepResult b = crane3d::step(model, x, u, dt, o, which);
        REQUIRE(a.x == b.x);
        REQUIRE(a.dx_dx == b.dx_dx);
        REQUIRE(a.dx_du == b.dx_du);
        REQUIRE(a.dx_dp == b.dx_dp);
        REQUIRE(a.stats.steps == b.stats.steps);
        REQUIRE(a.stats.rhs_evals == b.stats.rhs_evals);
        x = a.x;
      }
      // a copy steps on its own workspace, and a moved Stepper keeps working
      crane3d::Stepper copy = stepper;
      crane3d::Stepper moved = std::move(stepper);
      const Vec2 u(3.0, 1.0);
      CHECK(copy(x, u).x == moved(x, u).x);
    }
  }
  SolverOptions bad_tol;
  bad_tol.rtol = -1.0;
  CHECK_THROWS_WITH(crane3d::Stepper(model, 0.0), Catch::Contains("dt"));
  CHECK_THROWS_WITH(crane3d::Stepper(model, dt, bad_tol), Catch::Contains("rtol"));
}

TEST_CASE("Outputs that overflow are errors on every back end, never results", "[erk]") {
  // a cart 1e200 m out is a valid state (positions do not enter F), but its terminal cost
  // (1e200)^2 is not a number a caller can use
  const crane3d::Scenario sc = crane3d::transferScenario(5, 0.25);
  const CraneModel model(sc.params);
  const crane3d::QuadraticCost terminal_only(Mat8(Mat8::Zero()),
                                             Eigen::Matrix2d(Eigen::Matrix2d::Zero()),
                                             Mat8(Mat8::Identity()), Vec8(Vec8::Zero()));
  Vec8 far = sc.x0;
  far[0] = 1e200;
  for (auto m : {crane3d::Method::bdf, crane3d::Method::adams, crane3d::Method::dop853,
                 crane3d::Method::dopri5}) {
    SolverOptions o = sc.options;
    o.method = m;
    INFO(crane3d::methodName(m));
    CHECK(crane3d::simulate(model, far, sc.t_grid, sc.U, o).x.allFinite());
    try {
      crane3d::evaluateCost(model, far, sc.t_grid, sc.U, terminal_only, o);
      FAIL("an infinite J was returned");
    } catch (const crane3d::SolverError& e) {
      CHECK(e.flagName() == "NON_FINITE_OUTPUT");
    }
    CHECK_THROWS_AS(crane3d::costGradient(model, far, sc.t_grid, sc.U, terminal_only, o),
                    crane3d::SolverError);
  }
}

TEST_CASE("At rest the step sensitivities are the matrix exponential of the linearisation",
          "[erk]") {
  // At an equilibrium the variational equation has constant coefficients, so dx+/dx =
  // exp(A dt) and dx+/du = int_0^dt exp(A s) ds B exactly: the top blocks of exp(M dt) with
  // M = [A B; 0 0]. The error estimate sees nothing there (x does not move); without the
  // stability bound DOP853 took dt = 50 ms in one step, h rho = 36, and dx+/dx was off by
  // 2.5e6. With it the stiff mode (-720 1/s) is integrated at h rho <= 0.8 of the stability
  // limit: stable, accurate to ~5e-6 (DOP853) and ~0.1 (DOPRI5) where it still matters (dt
  // = 5 ms), to rounding once it has decayed; a bound of 0.25 buys 1e-7 and 4e-5.
  const CraneModel model{Params{}};
  const Vec8 x = Vec8::Zero();
  const Vec2 u = Vec2::Zero();
  CraneData d;
  model.calc(d, x, u);
  model.calcDiff(d, x, u);
  for (double bound : {0.8, 0.25})
    for (auto m : {crane3d::Method::dop853, crane3d::Method::dopri5})
      for (double dt : {0.005, 0.02, 0.05, 0.2}) {
        Eigen::Matrix<double, 10, 10> M = Eigen::Matrix<double, 10, 10>::Zero();
        M.topLeftCorner<8, 8>() = d.df_dx;
        M.topRightCorner<8, 2>() = d.df_du;
        const Eigen::Matrix<double, 10, 10> E = (M * dt).exp();
        SolverOptions o;
        o.method = m;
        o.stability_bound = bound;
        const crane3d::erk::StepResult r =
            crane3d::step(model, x, u, dt, o, crane3d::erk::StepSensitivity::state_control);
        const double ex = (r.dx_dx - E.topLeftCorner<8, 8>()).cwiseAbs().maxCoeff();
        const double eu = (r.dx_du - E.topRightCorner<8, 2>()).cwiseAbs().maxCoeff();
        INFO("bound " << bound << " " << crane3d::methodName(m) << " dt " << dt
                      << ": dx+/dx off by " << ex << ", dx+/du by " << eu << " in " << r.stats.steps
                      << " steps");
        // bounds on the error: [method][bound 0.8, 0.25] at dt = 5 ms, and once the stiff
        // mode has decayed (dt >= 50 ms)
        const bool d8 = m == crane3d::Method::dop853;
        const bool loose = bound > 0.5;
        const double ex_max = d8 ? (loose ? 1e-5 : 1e-6) : (loose ? 0.2 : 1e-4);
        CHECK(r.x.cwiseAbs().maxCoeff() == 0.0);
        CHECK(ex < ex_max);
        CHECK(eu < 1e-3 * ex_max);
        if (dt >= 0.05) CHECK(ex < (d8 ? 1e-8 : 1e-6));
      }
}

TEST_CASE("A transfer that starts at rest: the discrete gradient agrees with CVODES", "[erk]") {
  // the first second of controls is zero, so the crane sits at its equilibrium; the
  // gradient with respect to those controls is where an unbounded step went wrong
  crane3d::Scenario sc = crane3d::transferScenario(100, 5.0);
  sc.U.topRows(20).setZero();
  const CraneModel model(sc.params);
  SolverOptions ref = sc.options;
  ref.rtol = 1e-12;
  ref.atol = 1e-14;
  const crane3d::CostGradient g_ref =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, ref);
  SolverOptions o = sc.options;
  o.method = crane3d::Method::dop853;
  const crane3d::CostGradient g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  const double e = (g.dJ_dU - g_ref.dJ_dU).norm() / g_ref.dJ_dU.norm();
  INFO("relative deviation of dJ/dU " << e);
  CHECK(e < 1e-5);  // the gradient of a J computed at rtol 1e-8 (it was 3e128 unbounded)
}
