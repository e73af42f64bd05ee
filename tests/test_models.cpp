// The model concept (crane3d/model/concept.hpp) kept honest by a second model: the damped
// oscillator of tests/models/oscillator.hpp runs through the same algorithms as the seed's
// crane (derivatives against automatic differentiation, simulate, step with its
// sensitivities, Stepper, the cost and its adjoint gradient), and every oscillator result is
// checked against its closed form: the matrix exponential for x(t) and dx+/dx, dx+/du, and
// Van Loan's block exponential for the integral of a quadratic cost. Built into the core
// tests (the explicit methods) and the CVODES tests, where bdf and adams run it as well.
#include <Eigen/Dense>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <tuple>
#include <unsupported/Eigen/AutoDiff>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "crane3d/control/ekf.hpp"
#include "crane3d/identification/measurements.hpp"
#include "crane3d/model/concept.hpp"
#include "crane3d/sim/ensemble.hpp"
#include "crane3d/sim/integrate.hpp"
#include "models/oscillator.hpp"

namespace {

using crane3d::CraneModel;
using crane3d::Method;
using crane3d::SolverOptions;
using crane3d::StepSensitivity;
using crane3d::test::OscillatorModel;
using crane3d::test::OscillatorModelTpl;
using crane3d::test::OscillatorParamsTpl;

// A point inside each model's domain, and the same model on another scalar type.
template <class M>
struct Point;
template <>
struct Point<CraneModel> {
  static crane3d::State x() {
    crane3d::State x;
    x << 0.3, -0.2, 0.25, -0.15, 0.4, -0.3, 0.5, -0.6;
    return x;
  }
  static crane3d::Control u() { return crane3d::Control(3.0, -2.0); }
  template <class S>
  static crane3d::CraneModelTpl<S> on(const CraneModel& m) {
    return m.cast<S>();
  }
};
template <>
struct Point<OscillatorModel> {
  static Eigen::Vector2d x() { return Eigen::Vector2d(0.4, -0.7); }
  static Eigen::Matrix<double, 1, 1> u() { return Eigen::Matrix<double, 1, 1>(1.5); }
  template <class S>
  static OscillatorModelTpl<S> on(const OscillatorModel& m) {
    OscillatorParamsTpl<S> p;
    p.m = S(m.params().m);
    p.c = S(m.params().c);
    p.k = S(m.params().k);
    return OscillatorModelTpl<S>(p);
  }
};

using Models = std::tuple<CraneModel, OscillatorModel>;

}  // namespace

TEMPLATE_LIST_TEST_CASE(
    "models: calcDiff and the vector-Jacobian products agree with "
    "automatic differentiation of calc",
    "[models]", Models) {
  using M = TestType;
  constexpr int nx = M::nx, nu = M::nu, np = M::np;
  // fixed-size derivatives: a dynamic vector would be empty in the cast parameters, and
  // Eigen asserts on mixing sizes in a debug build
  using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, nx + nu, 1>>;
  const M model;
  const auto x = Point<M>::x();
  const auto u = Point<M>::u();
  typename M::Data d;
  REQUIRE(model.tryCalc(d, x, u));
  model.calcDiff(d, x, u);
  model.calcDiffParams(d, x, u);

  // AD of calc with respect to (x, u): the same templated code, another route to F's
  // derivatives than the hand-written calcDiff
  const auto ad_model = Point<M>::template on<AD>(model);
  Eigen::Matrix<AD, nx, 1> xa;
  Eigen::Matrix<AD, nu, 1> ua;
  for (int i = 0; i < nx; ++i) xa[i] = AD(x[i], nx + nu, i);
  for (int i = 0; i < nu; ++i) ua[i] = AD(u[i], nx + nu, nx + i);
  typename decltype(ad_model)::Data da;
  ad_model.calc(da, xa, ua);
  for (int r = 0; r < nx; ++r) {
    CHECK(da.f[r].value() == Approx(d.f[r]).epsilon(1e-14).margin(1e-14));
    for (int c = 0; c < nx; ++c)
      CHECK(da.f[r].derivatives()[c] == Approx(d.df_dx(r, c)).epsilon(1e-12).margin(1e-12));
    for (int c = 0; c < nu; ++c)
      CHECK(da.f[r].derivatives()[nx + c] == Approx(d.df_du(r, c)).epsilon(1e-12).margin(1e-12));
  }
  // w^T F_x, w^T F_u, w^T F_p against the products of the Jacobians calcDiff formed
  Eigen::Matrix<double, nx, 1> w;
  for (int i = 0; i < nx; ++i) w[i] = 0.3 + 0.1 * i * (i % 2 ? -1 : 1);
  Eigen::Matrix<double, nx, 1> wx;
  Eigen::Matrix<double, nu, 1> wu;
  Eigen::Matrix<double, np, 1> wp;
  model.vectorJacobianProduct(d, x, u, w, wx, wu, &wp);
  const Eigen::Matrix<double, nx, 1> wx_ref = d.df_dx.transpose() * w;
  const Eigen::Matrix<double, nu, 1> wu_ref = d.df_du.transpose() * w;
  const Eigen::Matrix<double, np, 1> wp_ref = d.df_dp.transpose() * w;
  CHECK((wx - wx_ref).norm() <= 1e-12 * (1 + wx_ref.norm()));
  CHECK((wu - wu_ref).norm() <= 1e-12 * (1 + wu_ref.norm()));
  CHECK((wp - wp_ref).norm() <= 1e-12 * (1 + wp_ref.norm()));
  // every name given and none twice (the sizes are fixed by the arrays' types)
  auto distinct = [](const auto& names) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i] == nullptr || std::string(names[i]).empty()) return false;
      for (std::size_t j = 0; j < i; ++j)
        if (std::string(names[i]) == names[j]) return false;
    }
    return true;
  };
  CHECK(distinct(M::stateNames()));
  CHECK(distinct(M::inputNames()));
  CHECK(distinct(M::sensorNames()));
  CHECK(distinct(M::paramNames()));
}

TEST_CASE("oscillator: calcDiffParams agrees with automatic differentiation in (m, c, k)",
          "[models]") {
  using AD = Eigen::AutoDiffScalar<Eigen::Vector3d>;
  const OscillatorModel model;
  const Eigen::Vector2d x = Point<OscillatorModel>::x();
  const Eigen::Matrix<double, 1, 1> u = Point<OscillatorModel>::u();
  OscillatorModel::Data d;
  model.calc(d, x, u);
  model.calcDiffParams(d, x, u);
  OscillatorParamsTpl<AD> pa;
  pa.m = AD(model.params().m, 3, 0);
  pa.c = AD(model.params().c, 3, 1);
  pa.k = AD(model.params().k, 3, 2);
  const OscillatorModelTpl<AD> ma(pa);
  OscillatorModelTpl<AD>::Data da;
  ma.calc(da, x.cast<AD>(), u.cast<AD>());
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      CHECK(da.f[r].derivatives()[c] == Approx(d.df_dp(r, c)).margin(1e-14));
}

namespace {

// The closed form of the oscillator x' = A x + B u with u held: x(h) = e^{A h} x0 +
// int_0^h e^{A s} ds B u, both blocks of one exponential of [[A, B], [0, 0]] h.
struct Exact {
  Eigen::Matrix3d M;  // [[A, B], [0, 0]]
  Eigen::Matrix2d A;
  Eigen::Vector2d B;
  explicit Exact(const OscillatorModel& m)
      : M(crane3d::test::augmentedDynamics(m)),
        A(M.topLeftCorner<2, 2>()),
        B(M.topRightCorner<2, 1>()) {}
  Eigen::Matrix3d aug(double h) const { return Eigen::Matrix3d((M * h).exp()); }
  Eigen::Vector2d step(const Eigen::Vector2d& x, double u, double h) const {
    const Eigen::Matrix3d E = aug(h);
    return E.topLeftCorner<2, 2>() * x + E.topRightCorner<2, 1>() * u;
  }
  // int_0^h (x - r)^T Q (x - r) + u R u dt by Van Loan: with z = (x, u, 1), z' = Mz z and
  // g = z^T W z, the integral is z0^T (F22^T F12) z0 for exp([[-Mz^T, W], [0, Mz]] h).
  double running(const Eigen::Vector2d& x, double u, double h, const Eigen::Matrix2d& Q, double R,
                 const Eigen::Vector2d& r) const {
    Eigen::Matrix4d Mz = Eigen::Matrix4d::Zero();
    Mz.topLeftCorner<2, 2>() = A;
    Mz.block<2, 1>(0, 2) = B;
    Eigen::Matrix4d W = Eigen::Matrix4d::Zero();
    W.topLeftCorner<2, 2>() = Q;
    W(2, 2) = R;
    W.block<2, 1>(0, 3) = -Q * r;
    W.block<1, 2>(3, 0) = -(Q * r).transpose();
    W(3, 3) = r.dot(Q * r);
    Eigen::Matrix<double, 8, 8> C = Eigen::Matrix<double, 8, 8>::Zero();
    C.topLeftCorner<4, 4>() = -Mz.transpose();
    C.topRightCorner<4, 4>() = W;
    C.bottomRightCorner<4, 4>() = Mz;
    const Eigen::Matrix<double, 8, 8> E = (C * h).exp();
    const Eigen::Matrix4d I = E.bottomRightCorner<4, 4>().transpose() * E.topRightCorner<4, 4>();
    const Eigen::Vector4d z(x[0], x[1], u, 1.0);
    return z.dot(I * z);
  }
};

struct Transfer {
  Eigen::VectorXd t;
  crane3d::RowsOf<1> U;
  Eigen::Matrix2d Q = Eigen::Vector2d(3.0, 0.5).asDiagonal();
  Eigen::Matrix<double, 1, 1> R = Eigen::Matrix<double, 1, 1>(0.2);
  Eigen::Matrix2d Qf = Eigen::Vector2d(10.0, 2.0).asDiagonal();
  Eigen::Vector2d ref = Eigen::Vector2d(0.5, 0.0);
  Eigen::Vector2d x0 = Eigen::Vector2d(0.4, -0.7);
  Transfer() : t(Eigen::VectorXd::LinSpaced(11, 0.0, 2.0)), U(10, 1) {
    for (int k = 0; k < 10; ++k) U(k, 0) = std::sin(0.7 * k) + 0.3;
  }
  crane3d::QuadraticCostOf<OscillatorModel> cost() const {
    return crane3d::QuadraticCostOf<OscillatorModel>(Q, R, Qf, ref);
  }
  // J in closed form
  double J(const OscillatorModel& m, const Eigen::Vector2d& x_start,
           const crane3d::RowsOf<1>& u) const {
    const Exact e(m);
    Eigen::Vector2d x = x_start;
    double J = 0;
    for (int k = 0; k < u.rows(); ++k) {
      const double h = t[k + 1] - t[k];
      J += e.running(x, u(k, 0), h, Q, R(0, 0), ref);
      x = e.step(x, u(k, 0), h);
    }
    return J + (x - ref).dot(Qf * (x - ref));
  }
};

// Every method this build has: the explicit ones always, CVODES' where it is linked.
std::vector<Method> methods() {
#ifdef CRANE3D_HAS_CVODES
  return {Method::dop853, Method::dopri5, Method::bdf, Method::adams};
#else
  return {Method::dop853, Method::dopri5};
#endif
}
// CVODES' multistep methods meet rtol 1e-11 with a global error some ten times the
// explicit ones' (its step sensitivities are those of the continuous solution, to the
// tolerance), so their bounds are ten times wider.
double slack(Method m) {
  return crane3d::isExplicit(m) ? 1.0 : 10.0;
}

SolverOptions tight(Method m) {
  SolverOptions o;
  o.method = m;
  o.rtol = 1e-11;
  o.atol = 1e-13;
  return o;
}

}  // namespace

TEST_CASE("oscillator: simulate with every method matches the matrix exponential", "[models]") {
  const OscillatorModel model;
  const Transfer tr;
  const Exact e(model);
  // dense output between the breakpoints, against the exponential from the last one
  const Eigen::VectorXd t_eval = Eigen::VectorXd::LinSpaced(7, 0.05, 1.85);
  for (Method m : methods()) {
    INFO(crane3d::methodName(m));
    const auto r = crane3d::simulate(model, tr.x0, tr.t, tr.U, tight(m), t_eval);
    Eigen::Vector2d x = tr.x0;
    for (int k = 0; k < 10; ++k) {
      for (Eigen::Index i = 0; i < t_eval.size(); ++i) {
        if (t_eval[i] < tr.t[k] || t_eval[i] >= tr.t[k + 1]) continue;
        const Eigen::Vector2d xe = e.step(x, tr.U(k, 0), t_eval[i] - tr.t[k]);
        CHECK((r.x_eval.row(i).transpose() - xe).norm() <= 1e-9 * slack(m));
      }
      x = e.step(x, tr.U(k, 0), tr.t[k + 1] - tr.t[k]);
      CHECK((r.x.row(k + 1).transpose() - x).norm() <= 1e-9 * slack(m));
    }
  }
}

TEST_CASE("oscillator: step and its sensitivities match the closed form", "[models]") {
  const OscillatorModel model;
  const Exact e(model);
  const Eigen::Vector2d x = Point<OscillatorModel>::x();
  const Eigen::Matrix<double, 1, 1> u = Point<OscillatorModel>::u();
  const double dt = 0.05;
  const Eigen::Matrix3d E = e.aug(dt);
  for (Method m : methods()) {
    INFO(crane3d::methodName(m));
    const auto s = crane3d::step(model, x, u, dt, tight(m), StepSensitivity::all);
    CHECK((s.x - e.step(x, u[0], dt)).norm() <= 1e-11 * slack(m));
    CHECK((s.dx_dx - E.topLeftCorner<2, 2>()).norm() <= 1e-9 * slack(m));
    CHECK((s.dx_du - E.topRightCorner<2, 1>()).norm() <= 1e-9 * slack(m));
    // dx+/dp by central differences of the closed form in (m, c, k)
    const auto& p0 = model.params();
    for (int j = 0; j < 3; ++j) {
      auto shifted = [&](double d) {
        auto p = p0;
        (j == 0 ? p.m : j == 1 ? p.c : p.k) += d;
        return Exact(OscillatorModel(p)).step(x, u[0], dt);
      };
      const double hp = 1e-5;
      const Eigen::Vector2d fd = (shifted(hp) - shifted(-hp)) / (2 * hp);
      CHECK((s.dx_dp.col(j) - fd).norm() <= 1e-8 * slack(m));
    }
    // a Stepper gives step()'s numbers bit for bit
    crane3d::StepperOf<OscillatorModel> stepper(model, dt, tight(m), StepSensitivity::all);
    const auto s2 = stepper(x, u);
    CHECK(s2.x == s.x);
    CHECK(s2.dx_dx == s.dx_dx);
    CHECK(s2.dx_dp == s.dx_dp);
  }
}

TEST_CASE("oscillator: J and its adjoint gradient match Van Loan's closed form", "[models]") {
  const OscillatorModel model;
  const Transfer tr;
  const auto cost = tr.cost();
  const double J_exact = tr.J(model, tr.x0, tr.U);
  for (Method m : methods()) {
    INFO(crane3d::methodName(m));
    const auto o = tight(m);
    const auto c = crane3d::evaluateCost(model, tr.x0, tr.t, tr.U, cost, o);
    CHECK(c.J == Approx(J_exact).epsilon(1e-9 * slack(m)));
    auto og = o;
    og.param_gradient = true;
    const auto g = crane3d::costGradient(model, tr.x0, tr.t, tr.U, cost, og);
    CHECK(g.J == Approx(J_exact).epsilon(1e-9 * slack(m)));
    // central differences of the closed-form J: a route independent of the integrator
    const double h = 1e-6;
    for (int k = 0; k < 10; ++k) {
      crane3d::RowsOf<1> Up = tr.U, Um = tr.U;
      Up(k, 0) += h;
      Um(k, 0) -= h;
      const double fd = (tr.J(model, tr.x0, Up) - tr.J(model, tr.x0, Um)) / (2 * h);
      CHECK(g.dJ_dU(k, 0) == Approx(fd).epsilon(1e-6).margin(1e-8));
    }
    for (int i = 0; i < 2; ++i) {
      Eigen::Vector2d xp = tr.x0, xm = tr.x0;
      xp[i] += h;
      xm[i] -= h;
      const double fd = (tr.J(model, xp, tr.U) - tr.J(model, xm, tr.U)) / (2 * h);
      CHECK(g.dJ_dx0[i] == Approx(fd).epsilon(1e-6).margin(1e-8));
    }
    for (int j = 0; j < 3; ++j) {
      auto at = [&](double d) {
        auto p = model.params();
        (j == 0 ? p.m : j == 1 ? p.c : p.k) += d;
        return tr.J(OscillatorModel(p), tr.x0, tr.U);
      };
      const double fd = (at(h) - at(-h)) / (2 * h);
      CHECK(g.dJ_dp[j] == Approx(fd).epsilon(1e-6).margin(1e-8));
    }
  }
}

TEST_CASE(
    "oscillator: measurement residuals, their Jacobians and the fit's gradient match the "
    "closed form",
    "[models]") {
  const Transfer tr;
  // q(t) in closed form along the transfer: the exponential from the last breakpoint
  using Controls = crane3d::RowsOf<1>;
  auto qAt = [&](const OscillatorModel& m, const Eigen::Vector2d& x0, const Controls& U, double t) {
    const Exact e(m);
    Eigen::Vector2d x = x0;
    for (int k = 0; k < 10; ++k) {
      const double h = tr.t[k + 1] - tr.t[k];
      if (t <= tr.t[k] + h) return e.step(x, U(k, 0), t - tr.t[k])[0];
      x = e.step(x, U(k, 0), h);
    }
    return x[0];
  };
  // samples off the grid, on it and at both ends, of a stiffer oscillator plus an offset
  Eigen::VectorXd tm(7);
  tm << 0.0, 0.13, 0.4, 0.77, 1.2, 1.55, 2.0;
  const OscillatorModel truth(crane3d::test::OscillatorParams{1.0, 0.3, 9.0});
  crane3d::RowMatrixXd y(7, 1);
  for (int i = 0; i < 7; ++i) y(i, 0) = qAt(truth, tr.x0, tr.U, tm[i]) + 0.01 * std::sin(3.0 * i);
  const double w = 2.0;
  const crane3d::MeasurementsOf<OscillatorModel> meas(tm, y, {0}, Eigen::VectorXd::Constant(1, w));
  const OscillatorModel model;
  auto residuals = [&](const OscillatorModel& m, const Eigen::Vector2d& x0, const Controls& U) {
    Eigen::VectorXd r(7);
    for (int i = 0; i < 7; ++i) r[i] = w * (qAt(m, x0, U, tm[i]) - y(i, 0));
    return r;
  };
  auto shifted = [&](int j, double d) {
    auto p = model.params();
    (j == 0 ? p.m : j == 1 ? p.c : p.k) += d;
    return OscillatorModel(p);
  };
  const Eigen::VectorXd r_exact = residuals(model, tr.x0, tr.U);
  const double hd = 1e-6;
  for (Method m : methods()) {
    INFO(crane3d::methodName(m));
    const auto r = crane3d::measurementResiduals(model, tr.x0, tr.t, tr.U, meas, tight(m));
    CHECK((r.r.col(0) - r_exact).norm() <= 1e-9 * slack(m));
    CHECK(r.J == Approx(0.5 * r_exact.squaredNorm()).epsilon(1e-9 * slack(m)));
    for (int i = 0; i < 2; ++i) {
      Eigen::Vector2d xp = tr.x0, xm = tr.x0;
      xp[i] += hd;
      xm[i] -= hd;
      const Eigen::VectorXd fd =
          (residuals(model, xp, tr.U) - residuals(model, xm, tr.U)) / (2 * hd);
      CHECK((r.dr_dx0.col(i) - fd).norm() <= 1e-7 * slack(m));
    }
    for (int j = 0; j < 3; ++j) {
      const Eigen::VectorXd fd =
          (residuals(shifted(j, hd), tr.x0, tr.U) - residuals(shifted(j, -hd), tr.x0, tr.U)) /
          (2 * hd);
      CHECK((r.dr_dp.col(j) - fd).norm() <= 1e-7 * slack(m));
    }
    if (!crane3d::isExplicit(m)) {
      CHECK_THROWS_AS(crane3d::measurementCostGradient(model, tr.x0, tr.t, tr.U, meas, tight(m)),
                      std::invalid_argument);
      continue;
    }
    auto o = tight(m);
    o.param_gradient = true;
    const auto g = crane3d::measurementCostGradient(model, tr.x0, tr.t, tr.U, meas, o);
    CHECK(g.J == Approx(0.5 * r_exact.squaredNorm()).epsilon(1e-9));
    auto J = [&](const OscillatorModel& mm, const Eigen::Vector2d& x0, const Controls& U) {
      return 0.5 * residuals(mm, x0, U).squaredNorm();
    };
    for (int k = 0; k < 10; ++k) {
      Controls Up = tr.U, Um = tr.U;
      Up(k, 0) += hd;
      Um(k, 0) -= hd;
      const double fd = (J(model, tr.x0, Up) - J(model, tr.x0, Um)) / (2 * hd);
      CHECK(g.dJ_dU(k, 0) == Approx(fd).epsilon(1e-6).margin(1e-9));
    }
    for (int j = 0; j < 3; ++j) {
      const double fd =
          (J(shifted(j, hd), tr.x0, tr.U) - J(shifted(j, -hd), tr.x0, tr.U)) / (2 * hd);
      CHECK(g.dJ_dp[j] == Approx(fd).epsilon(1e-6).margin(1e-9));
    }
    CHECK((g.dJ_dx0 - r.dr_dx0.transpose() * r.r.col(0)).norm() <= 1e-8);
  }
  // an output the model does not have is named
  CHECK_THROWS_WITH(crane3d::MeasurementsOf<OscillatorModel>(tm, y, {1}),
                    Catch::Contains("not one of the 1 outputs of the model 'oscillator'"));
}

TEST_CASE("models: bad input to a model's algorithms is a named error", "[models]") {
  const OscillatorModel model;
  const Transfer tr;
  SolverOptions o = tight(Method::dop853);
  o.atol_state = Eigen::VectorXd::Constant(8, 1e-9);  // the crane's length, not the model's
  CHECK_THROWS_WITH(crane3d::simulate(model, tr.x0, tr.t, tr.U, o),
                    Catch::Contains("atol_state has 8 entries; the model has 2 states"));
  o.atol_state = Eigen::VectorXd::Constant(2, 1e-9);
  CHECK_NOTHROW(crane3d::simulate(model, tr.x0, tr.t, tr.U, o));
  const Eigen::Vector2d bad(std::nan(""), 0.0);
  CHECK_THROWS_AS(crane3d::simulate(model, bad, tr.t, tr.U, tight(Method::dop853)),
                  crane3d::DomainError);
#ifdef CRANE3D_HAS_CVODES
  // the CVODES back end checks the state's size too, and refuses a non-finite state
  o.method = Method::bdf;
  o.atol_state = Eigen::VectorXd::Constant(8, 1e-9);
  CHECK_THROWS_WITH(crane3d::costGradient(model, tr.x0, tr.t, tr.U, tr.cost(), o),
                    Catch::Contains("atol_state has 8 entries; the model has 2 states"));
  CHECK_THROWS_AS(crane3d::StepperOf<OscillatorModel>(model, 0.05, tight(Method::bdf))(
                      bad, Eigen::Matrix<double, 1, 1>(0.0)),
                  crane3d::DomainError);
#else
  CHECK_THROWS_AS(crane3d::simulate(model, tr.x0, tr.t, tr.U, tight(Method::bdf)),
                  crane3d::UnavailableMethodError);
  CHECK_THROWS_AS(crane3d::StepperOf<OscillatorModel>(model, 0.05, tight(Method::bdf)),
                  crane3d::UnavailableMethodError);
#endif
  CHECK_THROWS_AS(OscillatorModel(crane3d::test::OscillatorParams{-1.0, 0.1, 1.0}),
                  crane3d::ParameterError);
}

TEST_CASE("oscillator: the ensembles give each model's closed form", "[models]") {
  const Transfer tr;
  std::vector<OscillatorModel> models;
  for (double m : {1.0, 2.0, 3.5})
    models.emplace_back(crane3d::test::OscillatorParams{m, 0.4, 6.0});
  std::vector<const OscillatorModel*> ptrs;
  for (const auto& m : models) ptrs.push_back(&m);
  const auto cost = tr.cost();
  const auto o = tight(Method::dop853);
  const auto c = crane3d::ensembleCost(ptrs, tr.x0, tr.t, tr.U, cost, o, true);
  const auto jac = crane3d::ensembleFinalJacobian(ptrs, tr.x0, tr.t, tr.U, o);
  REQUIRE(c.failed() == 0);
  for (std::size_t i = 0; i < models.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    CHECK(c.J[k] == Approx(tr.J(models[i], tr.x0, tr.U)).epsilon(1e-9));
    // x(t_N) and dx(t_N)/dU_k = (product of the later e^{A h}) times int e^{A s} ds B
    const Exact e(models[i]);
    Eigen::Vector2d x = tr.x0;
    for (int j = 0; j < 10; ++j) x = e.step(x, tr.U(j, 0), tr.t[j + 1] - tr.t[j]);
    CHECK((jac.x_final.row(k).transpose() - x).norm() <= 1e-9);
    CHECK((c.x_final.row(k).transpose() - x).norm() <= 1e-9);
    Eigen::Matrix2d later = Eigen::Matrix2d::Identity();
    for (int j = 9; j >= 0; --j) {
      const Eigen::Matrix3d E = e.aug(tr.t[j + 1] - tr.t[j]);
      const Eigen::Vector2d col = later * E.topRightCorner<2, 1>();
      CHECK((jac.dx_dU[i].col(j) - col).norm() <= 1e-9);
      later = later * E.topLeftCorner<2, 2>();
    }
  }
}

TEST_CASE(
    "oscillator: the EKF of a linear model is the Kalman filter of its exact "
    "discretisation",
    "[models]") {
  const OscillatorModel model;
  const double dt = 0.05;
  crane3d::EkfOptionsOf<OscillatorModel> o;
  o.process_std << 1e-3, 2e-2;
  o.measurement_std << 5e-3;
  o.initial_std << 1e-2, 0.3;
  o.step = tight(Method::dop853);
  crane3d::EkfOf<OscillatorModel> ekf(model, dt, o);
  // the reference: Kalman's recursion on x+ = Ad x + Bd u, y = q, with Ad, Bd from the
  // matrix exponential (the EKF's step sensitivities are the only route it takes to them)
  const Exact e(model);
  const Eigen::Matrix3d E = e.aug(dt);
  const Eigen::Matrix2d Ad = E.topLeftCorner<2, 2>();
  const Eigen::Vector2d Bd = E.topRightCorner<2, 1>();
  const Eigen::RowVector2d H(1.0, 0.0);
  Eigen::Vector2d x;
  Eigen::Matrix2d P;
  const Eigen::Matrix2d Qn = o.process_std.cwiseAbs2().asDiagonal();
  const double Rn = o.measurement_std[0] * o.measurement_std[0];
  for (int k = 0; k < 40; ++k) {
    const double y = 0.3 * std::cos(0.9 * k * dt) + 0.004 * std::sin(7.0 * k);
    const double u = std::sin(0.5 * k);
    if (k == 0) {
      // the first measurement initialises: q from y, qdot 0
      x << y, 0.0;
      P = o.initial_std.cwiseAbs2().asDiagonal();
    } else {
      x = Ad * x + Bd * u;
      P = Ad * P * Ad.transpose() + Qn;
      const double S = (H * P * H.transpose())(0, 0) + Rn;
      const Eigen::Vector2d K = P * H.transpose() / S;
      x += K * (y - H * x);
      const Eigen::Matrix2d IKH = Eigen::Matrix2d::Identity() - K * H;
      P = IKH * P * IKH.transpose() + K * Rn * K.transpose();
    }
    if (k > 0) ekf.predict(Eigen::Matrix<double, 1, 1>(u));
    ekf.update(Eigen::Matrix<double, 1, 1>(y));
    CHECK((ekf.state() - x).norm() <= 1e-8 * (1 + x.norm()));
    CHECK((ekf.covariance() - P).norm() <= 1e-8 * P.norm());
  }
  CHECK(ekf.resets() == 0);
  // a model without default noise levels: the filter says which option to set
  CHECK_THROWS_WITH(crane3d::EkfOf<OscillatorModel>(model, dt), Catch::Contains("process_std[0]"));
  CHECK_THROWS_AS(ekf.update(Eigen::Matrix<double, 1, 1>(std::nan(""))),
                  crane3d::InvalidMeasurementError);
}
