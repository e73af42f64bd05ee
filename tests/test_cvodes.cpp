// The CVODES layer: forward integration against an independent fixed-step RK4 written
// here, BDF against Adams, the adjoint gradient against central differences of the
// integrated cost, and every error path.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <limits>
#include <random>

#include "crane3d/sim/scenarios.hpp"
#include "support.hpp"

using namespace testing;
using crane3d::RowMatrixX2;
using crane3d::RowMatrixX8;
using crane3d::SolverOptions;

namespace {

// Classical RK4 with a fixed step that divides every control interval, so the
// breakpoints are hit exactly. Independent of CVODES; uses only F.
RowMatrixX8 rk4(const CraneModel& model, const Vec8& x0, const Eigen::VectorXd& t,
                const RowMatrixX2& U, int substeps, const Eigen::VectorXd* t_eval = nullptr,
                RowMatrixX8* x_eval = nullptr) {
  RowMatrixX8 xs(U.rows() + 1, 8);
  xs.row(0) = x0.transpose();
  Vec8 x = x0;
  Eigen::Index e = 0;
  for (Eigen::Index k = 0; k < U.rows(); ++k) {
    const Vec2 u = U.row(k).transpose();
    const double h = (t[k + 1] - t[k]) / substeps;
    for (int s = 0; s < substeps; ++s) {
      const double ts = t[k] + s * h;
      if (t_eval)
        for (; e < t_eval->size() && std::abs((*t_eval)[e] - ts) < 1e-12; ++e)
          x_eval->row(e) = x.transpose();
      const Vec8 k1 = evalF(model, x, u);
      const Vec8 k2 = evalF(model, x + 0.5 * h * k1, u);
      const Vec8 k3 = evalF(model, x + 0.5 * h * k2, u);
      const Vec8 k4 = evalF(model, x + h * k3, u);
      x += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    xs.row(k + 1) = x.transpose();
  }
  return xs;
}

double maxAbs(const RowMatrixX8& a, const RowMatrixX8& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

// A standard stream (stderr, stdout) redirected to a file while alive; tells whether
// anything was written.
class StreamCapture {
 public:
  explicit StreamCapture(std::FILE* stream) : stream_(stream), file_(std::tmpfile()) {
    std::fflush(stream_);
    saved_ = dup(fileno(stream_));
    dup2(fileno(file_), fileno(stream_));
  }
  ~StreamCapture() {
    restore();
    std::fclose(file_);
  }
  long bytes() {
    restore();
    std::fseek(file_, 0, SEEK_END);
    return std::ftell(file_);
  }

 private:
  void restore() {
    if (saved_ >= 0) {
      std::fflush(stream_);
      dup2(saved_, fileno(stream_));
      close(saved_);
      saved_ = -1;
    }
  }
  std::FILE* stream_;
  std::FILE* file_;
  int saved_ = -1;
};

}  // namespace

TEST_CASE("Forward integration agrees with an independent RK4 and converges with tolerance",
          "[cvodes]") {
  const crane3d::Scenario sc = crane3d::transferScenario();
  const CraneModel model(sc.params);
  // 50 ms intervals, 500 RK4 steps each (h = 1e-4 s); halving h changes the result by
  // far less than the tolerances below, so RK4 is the reference.
  const RowMatrixX8 ref = rk4(model, sc.x0, sc.t_grid, sc.U, 500);
  const RowMatrixX8 ref2 = rk4(model, sc.x0, sc.t_grid, sc.U, 250);
  REQUIRE(maxAbs(ref, ref2) < 1e-10);
  double prev = 1e300;
  for (double rtol : {1e-4, 1e-6, 1e-8, 1e-10}) {
    SolverOptions o;
    o.rtol = rtol;
    o.atol = rtol * 1e-2;
    const crane3d::Trajectory tr = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
    const double err = maxAbs(tr.x, ref);
    INFO("rtol " << rtol << ": max error " << err << ", steps " << tr.stats.steps);
    CHECK(err < prev);
    CHECK(err < 1e3 * rtol);
    prev = err;
  }
  CHECK(prev < 1e-8);
}

TEST_CASE("BDF and Adams agree at tight tolerance; dense output matches RK4", "[cvodes]") {
  const crane3d::Scenario sc = crane3d::transferScenario();
  const CraneModel model(sc.params);
  SolverOptions o;
  o.rtol = 1e-11;
  o.atol = 1e-13;
  Eigen::VectorXd te = Eigen::VectorXd::LinSpaced(41, 0.0, 5.0);
  te[7] = 0.8765;  // between grid points and between RK4 points: checked against BDF only
  const crane3d::Trajectory bdf = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o, te);
  o.method = crane3d::Method::adams;
  const crane3d::Trajectory adams = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o, te);
  CHECK(maxAbs(bdf.x, adams.x) < 1e-8);
  CHECK(maxAbs(bdf.x_eval, adams.x_eval) < 1e-8);
  CHECK(bdf.stats.steps > 0);
  CHECK(adams.stats.steps > 0);
  CHECK(bdf.stats.restarts == 100);
  // every 0.125 s is a multiple of the RK4 step
  RowMatrixX8 rk_eval(te.size(), 8);
  rk4(model, sc.x0, sc.t_grid, sc.U, 500, &te, &rk_eval);
  rk_eval.row(40) = bdf.x.row(100);
  for (Eigen::Index i = 0; i < te.size(); ++i) {
    if (i == 7) continue;
    INFO("t = " << te[i]);
    CHECK((bdf.x_eval.row(i) - rk_eval.row(i)).cwiseAbs().maxCoeff() < 1e-8);
  }
}

TEST_CASE("Carrying the step size across restarts gives the same trajectory", "[cvodes]") {
  const crane3d::Scenario sc = crane3d::transferScenario();
  const CraneModel model(sc.params);
  SolverOptions o = sc.options;
  o.carry_step = true;
  const auto carried = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
  o.carry_step = false;
  const auto fresh = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
  INFO("steps: carried " << carried.stats.steps << ", fresh " << fresh.stats.steps);
  CHECK(maxAbs(carried.x, fresh.x) < 1e-6);
  CHECK(carried.stats.restarts == 100);
}

namespace {

// Norm-wise relative error of a gradient block, ||adj - fd||_inf / ||fd||_inf: the
// components differ by orders of magnitude, and the finite differences of the small ones
// are dominated by the integration noise of J, which is absolute.
struct FdCheck {
  double diff = 0, norm = 0;
  void add(double adj, double fd) {
    diff = std::max(diff, std::abs(adj - fd));
    norm = std::max(norm, std::abs(fd));
  }
  double rel() const { return diff / norm; }
};

}  // namespace

TEST_CASE("Adjoint gradient equals central differences of J", "[cvodes]") {
  // Gradient at rtol 1e-10; J for the differences at rtol 1e-12, so that the integration
  // noise of J (~1e-10 absolute) divided by the step stays near 1e-7 relative. Steps:
  // 1e-3 N for forces (5e-5 for normalised signals), 1e-5 for x0, 1e-4 relative for p;
  // the O(step^2) truncation error is smaller still.
  for (bool actuator : {false, true}) {
    SECTION(actuator ? "actuator" : "forces") {
      crane3d::Scenario sc = crane3d::transferScenario();
      sc.params.actuator = actuator;
      if (actuator) sc.U /= 20.0;  // normalised signals
      const CraneModel model(sc.params);
      SolverOptions og = sc.options, oj = sc.options;
      og.rtol = 1e-10;
      og.atol = 1e-12;
      oj.rtol = 1e-12;
      oj.atol = 1e-14;
      const crane3d::CostGradient g =
          crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, og);
      const double J0 = crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, oj).J;
      CHECK(std::abs(g.J - J0) <= 1e-8 * J0);
      auto J = [&](const CraneModel& m, const Vec8& x0, const RowMatrixX2& U) {
        return crane3d::evaluateCost(m, x0, sc.t_grid, U, sc.cost, oj).J;
      };
      FdCheck cu, cx, cp;
      for (int k : {0, 1, 17, 42, 63, 99})
        for (int j = 0; j < 2; ++j) {
          const double h = actuator ? 5e-5 : 1e-3;
          RowMatrixX2 Up = sc.U, Um = sc.U;
          Up(k, j) += h;
          Um(k, j) -= h;
          cu.add(g.dJ_dU(k, j), (J(model, sc.x0, Up) - J(model, sc.x0, Um)) / (2 * h));
        }
      for (int i = 0; i < 8; ++i) {
        const double h = 1e-5;
        Vec8 xp = sc.x0, xm = sc.x0;
        xp[i] += h;
        xm[i] -= h;
        cx.add(g.dJ_dx0[i], (J(model, xp, sc.U) - J(model, xm, sc.U)) / (2 * h));
      }
      for (int i = 0; i < crane3d::kNp; ++i) {
        if (!actuator && i >= crane3d::kGainX) {
          CHECK(g.dJ_dp[i] == 0.0);
          continue;
        }
        const double v = sc.params.vector()[i], h = 1e-4 * v;
        Params pp = sc.params, pm = sc.params;
        auto vp = pp.vector(), vm = pm.vector();
        vp[i] += h;
        vm[i] -= h;
        pp.setVector(vp);
        pm.setVector(vm);
        cp.add(g.dJ_dp[i],
               (J(CraneModel(pp), sc.x0, sc.U) - J(CraneModel(pm), sc.x0, sc.U)) / (2 * h));
      }
      INFO("relative error: dJ/dU " << cu.rel() << ", dJ/dx0 " << cx.rel() << ", dJ/dp "
                                    << cp.rel());
      CHECK(cu.rel() <= 1e-6);
      CHECK(cx.rel() <= 1e-6);
      CHECK(cp.rel() <= 1e-6);
    }
  }
}

TEST_CASE("Error paths give named errors, print nothing and leave no leak", "[cvodes][memcheck]") {
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  StreamCapture capture(stderr);

  // the load is flung past the horizontal by an absurd force
  RowMatrixX2 U = sc.U;
  U.col(0).setConstant(5e3);
  try {
    crane3d::simulate(model, sc.x0, sc.t_grid, U, sc.options);
    FAIL("no domain error");
  } catch (const crane3d::IntegrationDomainError& e) {
    CHECK(e.time() > 0.0);
    CHECK(e.time() < 0.5);
    CHECK((e.status().condition == crane3d::DomainCondition::angle_out_of_range ||
           e.status().condition == crane3d::DomainCondition::rope_horizontal));
    CHECK(std::string(e.what()).find("domain") != std::string::npos);
  }
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, U, sc.cost, sc.options),
                  crane3d::IntegrationDomainError);

  // step limit
  SolverOptions o = sc.options;
  o.max_steps = 5;
  try {
    crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o);
    FAIL("no step-limit error");
  } catch (const crane3d::SolverError& e) {
    CHECK(e.flagName() == "CV_TOO_MUCH_WORK");
    CHECK(e.time() > 0.0);
    CHECK(!e.solverMessage().empty());
  }
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                  crane3d::SolverError);

  // rejected before integrating
  Eigen::VectorXd bad_t = sc.t_grid;
  bad_t[3] = bad_t[2];
  CHECK_THROWS_AS(crane3d::simulate(model, sc.x0, bad_t, sc.U), std::invalid_argument);
  CHECK_THROWS_AS(crane3d::simulate(model, sc.x0, sc.t_grid.head(5), sc.U), std::invalid_argument);
  RowMatrixX2 Unan = sc.U;
  Unan(4, 1) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(crane3d::simulate(model, sc.x0, sc.t_grid, Unan),
                    Catch::Contains("U[4, 1] is not finite"));
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, Unan, sc.cost),
                  std::invalid_argument);
  o = sc.options;
  o.rtol = -1;
  CHECK_THROWS_WITH(crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, o), Catch::Contains("rtol"));
  Vec8 x_bad = sc.x0;
  x_bad[2] = 2.0;
  CHECK_THROWS_AS(crane3d::simulate(model, x_bad, sc.t_grid, sc.U), crane3d::DomainError);
  Eigen::VectorXd te(1);
  te[0] = 9.0;
  CHECK_THROWS_AS(crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, sc.options, te),
                  std::invalid_argument);
  const crane3d::QuadraticCost wrong_rows(sc.cost.Q(), sc.cost.R(), sc.cost.Qf(),
                                          RowMatrixX8(RowMatrixX8::Zero(3, 8)));
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, wrong_rows),
                  std::invalid_argument);

  // and the happy path still works in the same process afterwards
  const auto g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
  CHECK(std::isfinite(g.J));
  CHECK(capture.bytes() == 0);
}

TEST_CASE("Solver warnings are neither printed nor taken for errors", "[cvodes]") {
  // At t = 1000 a first step of 1e-20 leaves t unchanged: CVODES warns (t + h = t) on the
  // first steps and goes on; SUNDIALS 6 hands warnings to the error handler, 7 to its
  // logger, which by default writes them on stdout.
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  const Eigen::VectorXd t = sc.t_grid.array() + 1000.0;
  SolverOptions o = sc.options;
  o.h_init = 1e-20;
  crane3d::Trajectory tr, ref;
  long out_bytes = 0, err_bytes = 0;
  {
    StreamCapture out(stdout), err(stderr);
    tr = crane3d::simulate(model, sc.x0, t, sc.U, o);
    out_bytes = out.bytes();
    err_bytes = err.bytes();
  }
  CHECK(out_bytes == 0);
  CHECK(err_bytes == 0);
  ref = crane3d::simulate(model, sc.x0, t, sc.U, sc.options);
  CHECK(maxAbs(tr.x, ref.x) < 1e-6);
}

TEST_CASE("A per-interval reference and a user-defined cost", "[cvodes]") {
  const crane3d::Scenario sc = crane3d::transferScenario(20, 1.0);
  const CraneModel model(sc.params);
  // N + 1 identical rows reproduce the constant reference exactly
  const RowMatrixX8 rows = sc.cost.xRef().replicate(21, 1);
  const crane3d::QuadraticCost per(sc.cost.Q(), sc.cost.R(), sc.cost.Qf(), rows);
  const auto a = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
  const auto b = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, per, sc.options);
  CHECK(a.J == b.J);
  CHECK((a.dJ_dU - b.dJ_dU).cwiseAbs().maxCoeff() == 0.0);

  // terminal cost only, J = (y(T) - 0.3)^2, with a gradient checked by central differences
  struct EndY : crane3d::Cost {
    double running(double, int, const crane3d::State&, const crane3d::Control&, crane3d::State* gx,
                   crane3d::Control* gu) const override {
      if (gx) gx->setZero();
      if (gu) gu->setZero();
      return 0.0;
    }
    double terminal(const crane3d::State& x, crane3d::State* px) const override {
      if (px) {
        px->setZero();
        (*px)[1] = 2 * (x[1] - 0.3);
      }
      return (x[1] - 0.3) * (x[1] - 0.3);
    }
  } endy;
  SolverOptions o;
  o.rtol = 1e-11;
  o.atol = 1e-13;
  const auto g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, endy, o);
  CHECK(g.J == Approx((g.x(20, 1) - 0.3) * (g.x(20, 1) - 0.3)).epsilon(1e-14));
  RowMatrixX2 Up = sc.U, Um = sc.U;
  Up(5, 1) += 1e-3;
  Um(5, 1) -= 1e-3;
  const double fd = (crane3d::evaluateCost(model, sc.x0, sc.t_grid, Up, endy, o).J -
                     crane3d::evaluateCost(model, sc.x0, sc.t_grid, Um, endy, o).J) /
                    2e-3;
  CHECK(g.dJ_dU(5, 1) == Approx(fd).epsilon(1e-6));
}

TEST_CASE("An exception thrown by a user cost propagates through the solver without leaks",
          "[cvodes][memcheck]") {
  const crane3d::Scenario sc = crane3d::transferScenario(4, 0.2);
  const CraneModel model(sc.params);
  struct Throws : crane3d::Cost {
    double running(double t, int, const crane3d::State&, const crane3d::Control&,
                   crane3d::State* gx, crane3d::Control* gu) const override {
      if (gx) gx->setZero();
      if (gu) gu->setZero();
      if (t > 0.1) throw std::runtime_error("user cost failed");
      return 1.0;
    }
    double terminal(const crane3d::State&, crane3d::State* px) const override {
      if (px) px->setZero();
      return 0.0;
    }
  } throws;
  CHECK_THROWS_WITH(crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, throws),
                    "user cost failed");
  CHECK_THROWS_WITH(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, throws),
                    "user cost failed");
}

TEST_CASE("Fixed-size SUNDIALS kernels equal the serial originals", "[cvodes]") {
  const crane3d::detail::ContextPtr context = crane3d::detail::makeContext();
  SUNContext ctx = context.get();
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-2, 2);
  auto pair = [&](double lo) {
    N_Vector s = N_VNew_Serial(8, ctx);
    N_Vector f = crane3d::detail::newFixedVector<8>(ctx);
    for (int i = 0; i < 8; ++i) NV_Ith_S(s, i) = NV_Ith_S(f, i) = lo + std::abs(U(rng));
    return std::make_pair(s, f);
  };
  auto same = [](N_Vector a, N_Vector b) {
    for (int i = 0; i < 8; ++i)
      if (std::abs(NV_Ith_S(a, i) - NV_Ith_S(b, i)) > 1e-15 * (1 + std::abs(NV_Ith_S(a, i))))
        return false;
    return true;
  };
  for (int trial = 0; trial < 20; ++trial) {
    auto [xs, xf] = pair(-1.0);
    auto [ys, yf] = pair(0.1);
    auto [zs, zf] = pair(0.0);
    auto [ws, wf] = pair(0.5);
    const double a = U(rng), b = U(rng);
    N_VLinearSum(a, xs, b, ys, zs);
    N_VLinearSum(a, xf, b, yf, zf);
    CHECK(same(zs, zf));
    N_VLinearSum(a, xs, b, ys, xs);  // aliasing
    N_VLinearSum(a, xf, b, yf, xf);
    CHECK(same(xs, xf));
    N_VProd(xs, ys, zs);
    N_VProd(xf, yf, zf);
    CHECK(same(zs, zf));
    N_VDiv(xs, ys, zs);
    N_VDiv(xf, yf, zf);
    CHECK(same(zs, zf));
    N_VScale(a, xs, zs);
    N_VScale(a, xf, zf);
    CHECK(same(zs, zf));
    N_VAbs(xs, zs);
    N_VAbs(xf, zf);
    CHECK(same(zs, zf));
    N_VInv(ys, zs);
    N_VInv(yf, zf);
    CHECK(same(zs, zf));
    N_VAddConst(xs, b, zs);
    N_VAddConst(xf, b, zf);
    CHECK(same(zs, zf));
    N_VCompare(0.7, xs, zs);
    N_VCompare(0.7, xf, zf);
    CHECK(same(zs, zf));
    CHECK(N_VDotProd(xs, ys) == Approx(N_VDotProd(xf, yf)).epsilon(1e-14));
    CHECK(N_VMaxNorm(xs) == N_VMaxNorm(xf));
    CHECK(N_VMin(xs) == N_VMin(xf));
    CHECK(N_VL1Norm(xs) == Approx(N_VL1Norm(xf)).epsilon(1e-14));
    CHECK(N_VWrmsNorm(xs, ws) == Approx(N_VWrmsNorm(xf, wf)).epsilon(1e-14));
    CHECK(N_VWL2Norm(xs, ws) == Approx(N_VWL2Norm(xf, wf)).epsilon(1e-14));
    N_VCompare(0.5, xs, zs);
    N_VCompare(0.5, xf, zf);
    CHECK(N_VWrmsNormMask(ys, ws, zs) == Approx(N_VWrmsNormMask(yf, wf, zf)).epsilon(1e-14));
    // fused operations: the fixed ones against the serial fallbacks
    double c[3] = {a, b, 0.3};
    N_Vector Xs[3] = {xs, ys, ws}, Xf[3] = {xf, yf, wf};
    N_VLinearCombination(3, c, Xs, zs);
    N_VLinearCombination(3, c, Xf, zf);
    CHECK(same(zs, zf));
    N_Vector Zs[2] = {zs, ws}, Zf[2] = {zf, wf}, Ys[2] = {ys, ws}, Yf[2] = {yf, wf};
    N_VScaleAddMulti(2, c, xs, Ys, Zs);
    N_VScaleAddMulti(2, c, xf, Yf, Zf);
    CHECK(same(zs, zf));
    CHECK(same(ws, wf));
    double ds[2], df[2];
    N_VDotProdMulti(2, xs, Ys, ds);
    N_VDotProdMulti(2, xf, Yf, df);
    CHECK(ds[0] == Approx(df[0]).epsilon(1e-14));
    N_Vector cf = N_VClone(xf);  // clones keep the kernels and the length
    CHECK(N_VGetLength(cf) == 8);
    CHECK(cf->ops == xf->ops);
    N_VDestroy(cf);
    for (N_Vector v : {xs, ys, zs, ws, xf, yf, zf, wf}) N_VDestroy(v);
  }
}

TEST_CASE("CVODES gradient under a memory limit: tapes rebuilt block by block", "[cvodes]") {
  const crane3d::Scenario sc = crane3d::transferScenario(200, 2.0);
  const CraneModel model(sc.params);
  SolverOptions o = sc.options;
  const crane3d::CostGradient full =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  CHECK(full.forward.recomputed_steps == 0);
  // room for the outputs and about 40 intervals' tapes: five blocks
  o.memory_limit = crane3d::detail::baseGradientBytes(200) + 40 * 100.0 * 1024;
  const crane3d::CostGradient blocked =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o);
  CHECK(blocked.forward.recomputed_steps > 0);
  // the rebuilt tapes repeat the first pass to the solver's tolerance, not bit for bit
  CHECK(std::abs(blocked.J - full.J) <= 1e-9 * full.J);
  CHECK((blocked.dJ_dU - full.dJ_dU).norm() <= 1e-6 * full.dJ_dU.norm());
  CHECK((blocked.dJ_dx0 - full.dJ_dx0).norm() <= 1e-6 * full.dJ_dx0.norm());
  CHECK((blocked.dJ_dp - full.dJ_dp).norm() <= 1e-6 * full.dJ_dp.norm());
}

TEST_CASE("Checkpoint sizes and memory limits are refused before integrating",
          "[cvodes][memcheck]") {
  // checkpoint_steps = 2^62 overflowed inside CVodeAdjInit, 2^31 took the machine's
  // memory, 1e8 hung: each is now a MemoryLimitError (a std::bad_alloc) up front
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  for (long n : {1L << 62, 1L << 31, 100000000L}) {
    SolverOptions o = sc.options;
    o.checkpoint_steps = n;
    CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                    crane3d::MemoryLimitError);
    CHECK_THROWS_WITH(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                      Catch::Contains("checkpoint_steps") && Catch::Contains("memory_limit"));
  }
  SolverOptions o = sc.options;
  o.memory_limit = 100.0;
  CHECK_THROWS_AS(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o), std::bad_alloc);
  o.memory_limit = -1;
  CHECK_THROWS_WITH(crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, o),
                    Catch::Contains("memory_limit"));
}

namespace {
// A cost whose state gradient turns NaN before t_bad: only the backward pass asks for it.
class NanGradientCost : public crane3d::Cost {
 public:
  NanGradientCost(const crane3d::QuadraticCost& base, double t_bad) : base_(base), t_bad_(t_bad) {}
  double running(double t, int k, const crane3d::State& x, const crane3d::Control& u,
                 crane3d::State* g_x, crane3d::Control* g_u) const override {
    const double g = base_.running(t, k, x, u, g_x, g_u);
    if (g_x && t < t_bad_) g_x->setConstant(std::numeric_limits<double>::quiet_NaN());
    return g;
  }
  double terminal(const crane3d::State& x, crane3d::State* phi_x) const override {
    return base_.terminal(x, phi_x);
  }

 private:
  const crane3d::QuadraticCost& base_;
  double t_bad_;
};
}  // namespace

TEST_CASE("A failure in the backward pass reports the backward problem's time", "[cvodes]") {
  // the backward problem of the last interval fails near t_bad inside (t_9, t_10); the
  // forward memory, which the error used to read, would say t_10
  const crane3d::Scenario sc = crane3d::transferScenario(10, 0.5);
  const CraneModel model(sc.params);
  const double t_bad = 0.5 * (sc.t_grid[9] + sc.t_grid[10]);
  const NanGradientCost cost(sc.cost, t_bad);
  try {
    crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, cost, sc.options);
    FAIL("no backward failure");
  } catch (const crane3d::SolverError& e) {
    INFO(e.what());
    CHECK(e.time() < sc.t_grid[10]);
    CHECK(e.time() >= sc.t_grid[9]);
  }
}
