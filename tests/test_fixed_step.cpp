// The fixed-step discrete step (crane3d/sim/fixed/stepper.hpp) against independent routes:
// on the linear oscillator, each method's x+ is its stability function at h [[A, B], [0, 0]],
// which for Gauss-Legendre with s stages is the (s, s) Pade approximant of exp, for Radau
// IIA the (s - 1, s) one and for RK4 the Taylor polynomial of degree 4 (written here from
// the Pade formula, not from a tableau); on the crane, the order of convergence against an
// rtol 1e-13 DOP853 step, and the sensitivities against central differences of x+.
#include <Eigen/Dense>
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "crane3d/sim/fixed/stepper.hpp"
#include "crane3d/sim/integrate.hpp"
#include "models/oscillator.hpp"

namespace {

using crane3d::FixedScheme;
using crane3d::FixedStepOptions;
using crane3d::StepSensitivity;
using crane3d::test::OscillatorModel;

struct Variant {
  FixedScheme scheme;
  int stages;
  int order;
  int k, m;  // the Pade degrees of the stability function (RK4: Taylor, k = 4, m = -1)
};
const std::vector<Variant>& variants() {
  static const std::vector<Variant> v = {
      {FixedScheme::rk4, 4, 4, 4, -1},           {FixedScheme::gauss_legendre, 1, 2, 1, 1},
      {FixedScheme::gauss_legendre, 2, 4, 2, 2}, {FixedScheme::gauss_legendre, 3, 6, 3, 3},
      {FixedScheme::radau_iia, 1, 1, 0, 1},      {FixedScheme::radau_iia, 2, 3, 1, 2},
      {FixedScheme::radau_iia, 3, 5, 2, 3}};
  return v;
}
std::string label(const Variant& v) {
  return std::string(crane3d::fixedSchemeName(v.scheme)) + " s=" + std::to_string(v.stages);
}
FixedStepOptions options(const Variant& v, int steps) {
  FixedStepOptions o;
  o.scheme = v.scheme;
  o.stages = v.stages;
  o.steps = steps;
  o.newton_tol = 1e-14;
  return o;
}

double factorial(int n) {
  return n <= 1 ? 1.0 : n * factorial(n - 1);
}

// R(Z) for the variant: Q_km(Z)^-1 P_km(Z), or the Taylor polynomial for RK4
Eigen::Matrix3d stabilityFunction(const Variant& v, const Eigen::Matrix3d& Z) {
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  if (v.m < 0) {
    Eigen::Matrix3d R = I, term = I;
    for (int j = 1; j <= v.k; ++j) {
      term = term * Z / j;
      R += term;
    }
    return R;
  }
  const int k = v.k, m = v.m;
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero(), Q = Eigen::Matrix3d::Zero(), Zj = I;
  for (int j = 0; j <= std::max(k, m); ++j) {
    if (j <= k)
      P += factorial(k + m - j) * factorial(k) /
           (factorial(k + m) * factorial(j) * factorial(k - j)) * Zj;
    if (j <= m)
      Q += (j % 2 ? -1.0 : 1.0) * factorial(k + m - j) * factorial(m) /
           (factorial(k + m) * factorial(j) * factorial(m - j)) * Zj;
    Zj = Zj * Z;
  }
  return Q.lu().solve(P);
}

// (x+, u) = R(h Maug)^n (x, u) for the oscillator with u held
Eigen::Matrix3d closedForm(const Variant& v, const OscillatorModel& model, double dt, int n) {
  const Eigen::Matrix3d R =
      stabilityFunction(v, crane3d::test::augmentedDynamics(model) * (dt / n));
  Eigen::Matrix3d E = Eigen::Matrix3d::Identity();
  for (int i = 0; i < n; ++i) E = R * E;
  return E;
}

}  // namespace

TEST_CASE(
    "fixed step: on the oscillator every method is its stability function, derivatives "
    "included",
    "[fixed]") {
  const OscillatorModel model;
  const Eigen::Vector2d x(0.4, -0.7);
  const Eigen::Matrix<double, 1, 1> u(1.5);
  const double dt = 0.2;
  for (const Variant& v : variants()) {
    for (int n : {1, 3}) {
      INFO(label(v) << " steps=" << n);
      crane3d::FixedStepperOf<OscillatorModel> step(model, dt, options(v, n), StepSensitivity::all);
      const auto r = step(x, u);
      const Eigen::Matrix3d E = closedForm(v, model, dt, n);
      const Eigen::Vector2d x_exact = E.topLeftCorner<2, 2>() * x + E.topRightCorner<2, 1>() * u;
      CHECK((r.x - x_exact).norm() <= 1e-13);
      CHECK((r.dx_dx - E.topLeftCorner<2, 2>()).norm() <= 1e-13);
      CHECK((r.dx_du - E.topRightCorner<2, 1>()).norm() <= 1e-13);
      // dx+/dp by central differences of the closed form in (m, c, k)
      for (int j = 0; j < 3; ++j) {
        auto at = [&](double d) {
          auto p = model.params();
          (j == 0 ? p.m : j == 1 ? p.c : p.k) += d;
          const Eigen::Matrix3d Ep = closedForm(v, OscillatorModel(p), dt, n);
          return Eigen::Vector2d(Ep.topLeftCorner<2, 2>() * x + Ep.topRightCorner<2, 1>() * u);
        };
        const double h = 1e-6;
        CHECK((r.dx_dp.col(j) - (at(h) - at(-h)) / (2 * h)).norm() <= 1e-8);
      }
      // no sensitivities asked: the same x+, bit for bit
      crane3d::FixedStepperOf<OscillatorModel> plain(model, dt, options(v, n));
      CHECK(plain(x, u).x == r.x);
    }
  }
}

TEST_CASE("fixed step: on the crane each method converges at its order to an rtol 1e-13 step",
          "[fixed]") {
  const crane3d::CraneModel model;
  crane3d::State x;
  // swinging, both drives well outside the friction band (|v| >> v_eps = 0.01 m/s)
  x << 0.1, -0.2, 0.15, -0.1, 0.5, -0.4, 0.3, 0.2;
  const crane3d::Control u(2.0, -1.5);
  crane3d::SolverOptions ref_o;
  ref_o.method = crane3d::Method::dop853;
  ref_o.rtol = 1e-13;
  ref_o.atol = 1e-15;
  for (const Variant& v : variants()) {
    INFO(label(v));
    // sub-steps of 5 and 2.5 ms: h |lambda| <= 0.35 for the drives' fastest mode (-70 1/s
    // here), where the error is asymptotic, and Gauss-Legendre 3's error still 1e-10
    const double dt = 0.01;
    const crane3d::State ref = crane3d::step(model, x, u, dt, ref_o).x;
    double err[2];
    for (int i = 0; i < 2; ++i) {
      crane3d::FixedStepper step(model, dt, options(v, 2 << i));
      err[i] = (step(x, u).x - ref).cwiseAbs().maxCoeff();
    }
    REQUIRE(err[1] > 1e-12);
    const double observed = std::log2(err[0] / err[1]);
    CHECK(observed >= v.order - 0.5);
    CHECK(observed <= v.order + 1.5);
  }
}

TEST_CASE("fixed step: the crane's sensitivities are central differences of its x+", "[fixed]") {
  const crane3d::CraneModel model;
  crane3d::State x;
  // the cart in the friction band: the stiff case the implicit methods are for
  x << 0.1, -0.2, 0.15, -0.1, 0.004, -0.002, 0.3, 0.2;
  const crane3d::Control u(2.0, -1.5);
  const double dt = 0.02;
  for (const Variant& v : variants()) {
    INFO(label(v));
    const FixedStepOptions o = options(v, v.scheme == FixedScheme::rk4 ? 8 : 1);
    crane3d::FixedStepper step(model, dt, o, StepSensitivity::all);
    const auto r = step(x, u);
    crane3d::FixedStepper plain(model, dt, o);
    const double h = 1e-6;
    // column j of (x, u) by central differences of x+
    auto central = [&](int j) {
      crane3d::State xp = x, xm = x;
      crane3d::Control up = u, um = u;
      if (j < 8) {
        xp[j] += h;
        xm[j] -= h;
      } else {
        up[j - 8] += h;
        um[j - 8] -= h;
      }
      return crane3d::State((plain(xp, up).x - plain(xm, um).x) / (2 * h));
    };
    for (int j = 0; j < 10; ++j) {
      const crane3d::State d = central(j);
      const crane3d::State col =
          j < 8 ? crane3d::State(r.dx_dx.col(j)) : crane3d::State(r.dx_du.col(j - 8));
      CHECK((col - d).norm() <= 1e-6 * (1 + d.norm()));
    }
    const auto p0 = model.params().vector();
    for (int j = 0; j < crane3d::kNp; ++j) {
      const double hp = 1e-6 * (1 + std::abs(p0[j]));
      auto shifted = [&](double d) {
        auto pv = p0;
        pv[j] += d;
        crane3d::Params p = model.params();
        p.setVector(pv);
        crane3d::FixedStepper s(crane3d::CraneModel(p), dt, o);
        return s(x, u).x;
      };
      const crane3d::State fd = (shifted(hp) - shifted(-hp)) / (2 * hp);
      CHECK((r.dx_dp.col(j) - fd).norm() <= 1e-5 * (1 + fd.norm()));
    }
  }
}

TEST_CASE(
    "fixed step: bad options, input and a Newton iteration that does not converge are "
    "named errors",
    "[fixed]") {
  const crane3d::CraneModel model;
  FixedStepOptions o;
  o.stages = 4;
  CHECK_THROWS_WITH(crane3d::FixedStepper(model, 0.02, o),
                    Catch::Contains("stages = 4 is outside [1, 3] for radau_iia"));
  o.stages = 2;
  o.steps = 0;
  CHECK_THROWS_WITH(crane3d::FixedStepper(model, 0.02, o), Catch::Contains("steps = 0"));
  o.steps = 1;
  CHECK_THROWS_WITH(crane3d::FixedStepper(model, 0.0, o), Catch::Contains("dt must be finite"));
  o.newton_iterations = 0;
  CHECK_THROWS_WITH(crane3d::FixedStepper(model, 0.02, o), Catch::Contains("newton_iterations"));
  o.newton_iterations = 10;
  crane3d::FixedStepper step(model, 0.02, o, StepSensitivity::state_control);
  crane3d::State x = crane3d::State::Zero();
  CHECK_THROWS_AS(step(x, crane3d::Control(std::nan(""), 0.0)), std::invalid_argument);
  x[2] = 2.0;  // a rope angle beyond the horizontal
  CHECK_THROWS_AS(step(x, crane3d::Control::Zero()), crane3d::DomainError);
  // one Newton iteration cannot meet 1e-15 on a large swing through the friction band
  x << 0.0, 0.0, 0.5, -0.4, 0.003, -0.004, 1.0, -1.2;
  o.newton_iterations = 1;
  o.newton_tol = 1e-15;
  crane3d::FixedStepper one(model, 0.05, o);
  CHECK_THROWS_AS(one(x, crane3d::Control(5.0, -5.0)), crane3d::SolverError);
  CHECK_THROWS_WITH(one(x, crane3d::Control(5.0, -5.0)),
                    Catch::Contains("FIXED_NEWTON_FAIL") && Catch::Contains("did not converge"));
}
