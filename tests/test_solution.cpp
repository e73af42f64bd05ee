// F(x, u) judged from outside: the residual of the nonlinear system (18), the pendulum
// equations (14)-(15) in their implicit form, and the seed's second ("rejected") solution
// route (51)-(56), implemented here independently of the model's closed form.
#include <algorithm>
#include <array>
#include <catch2/catch.hpp>
#include <cmath>

#include "support.hpp"

using namespace testing;

namespace {

// Roots of a z^2 + 2 b z + c = 0 without cancellation (a != 0).
std::array<double, 2> quadRoots(double a, double b, double c) {
  const double disc = std::max(b * b - a * c, 0.0);
  const double q = -(b + std::copysign(std::sqrt(disc), b));
  const double r1 = q / a;
  const double r2 = (q != 0.0) ? c / q : r1;
  return {r1, r2};
}

// (18) residual of a candidate (X, Y), relative to the size of its terms.
double residual18(const Aux& a, double X, double Y) {
  const double R = std::hypot(X, Y);
  const double r1 = std::abs(a.A1 + a.B1 * R - a.C1 * X) /
                    std::max(std::abs(a.A1) + std::abs(a.B1) * R + a.C1 * std::abs(X), 1e-300);
  const double r2 = std::abs(a.A2 + a.B2 * R - a.C2 * Y) /
                    std::max(std::abs(a.A2) + std::abs(a.B2) * R + a.C2 * std::abs(Y), 1e-300);
  return std::max(r1, r2);
}

// The rejected route: a quadratic in X (55) and one in Y (56), four pairs, keep those
// that satisfy (18). Returns every pair whose residual is below tol.
std::vector<std::array<double, 2>> rejectedRoute(const Aux& a, double tol) {
  const double C1 = a.C1, C2 = a.C2, A1 = a.A1, A2 = a.A2, B1 = a.B1, B2 = a.B2;
  const double lead = C1 * C1 * C2 * C2 - C2 * C2 * B1 * B1 - C1 * C1 * B2 * B2;
  const double E = A1 * B2 - A2 * B1;
  const auto xs = quadRoots(lead, C1 * B2 * E - A1 * C1 * C2 * C2, A1 * A1 * C2 * C2 - E * E);
  const auto ys = quadRoots(lead, -C2 * B1 * E - A2 * C2 * C1 * C1, A2 * A2 * C1 * C1 - E * E);
  std::vector<std::array<double, 2>> out;
  for (double X : xs)
    for (double Y : ys)
      if (residual18(a, X, Y) < tol) {
        const bool dup = std::any_of(out.begin(), out.end(), [&](const std::array<double, 2>& p) {
          return std::abs(p[0] - X) <= 1e-12 * (1 + std::abs(X)) &&
                 std::abs(p[1] - Y) <= 1e-12 * (1 + std::abs(Y));
        });
        if (!dup) out.push_back({X, Y});
      }
  return out;
}

}  // namespace

TEST_CASE("F solves (18) to 1e-12 relative on 10^4 random states per parameter set") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      Sampler sampler(42, set.max_angle);
      double worst = 0.0;
      for (int k = 0; k < 10000; ++k) {
        const Sample s = sampler.draw(model);
        const Vec8 f = evalF(model, s.x, s.u);
        worst = std::max(worst, residual18(auxRef(set.p, s.x, s.u), f[4], f[5]));
      }
      INFO("worst relative residual of (18): " << worst);
      CHECK(worst <= 1e-12);
    }
  }
}

TEST_CASE("F's pendulum rows satisfy (14)-(15) and the kinematic rows (32)") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      Sampler sampler(7, set.max_angle);
      const double l = set.p.rope_length, g = set.p.g;
      double worst = 0.0;
      for (int k = 0; k < 2000; ++k) {
        const Sample s = sampler.draw(model);
        const Vec8 f = evalF(model, s.x, s.u);
        REQUIRE(f.head<4>() == s.x.tail<4>());
        const Aux a = auxRef(set.p, s.x, s.u);
        const double R = std::hypot(f[4], f[5]);
        for (int axis = 0; axis < 2; ++axis) {
          const double sa = std::sin(s.x[2 + axis]), ca = std::cos(s.x[2 + axis]);
          const double w = s.x[6 + axis], acc = f[4 + axis], angacc = f[6 + axis];
          // (14): -X - s3 (g T + S R) = l (alpha_ddot c3 - alpha_dot^2 s3)
          const double lhs = -acc - sa * (g * a.T + a.S * R);
          const double rhs = l * (angacc * ca - w * w * sa);
          const double scale = std::abs(acc) + std::abs(sa) * (g * a.T + a.S * R) +
                               l * (std::abs(angacc * ca) + w * w * std::abs(sa));
          worst = std::max(worst, std::abs(lhs - rhs) / scale);
        }
      }
      INFO("worst relative residual of (14)-(15): " << worst);
      CHECK(worst <= 1e-12);
    }
  }
}

TEST_CASE("F agrees with the seed's rejected route (51)-(56)") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      Sampler sampler(11, set.max_angle);
      double worst = 0.0;
      int unique = 0;
      for (int k = 0; k < 5000; ++k) {
        const Sample s = sampler.draw(model);
        const Vec8 f = evalF(model, s.x, s.u);
        const auto sols = rejectedRoute(auxRef(set.p, s.x, s.u), 1e-9);
        REQUIRE(!sols.empty());
        unique += sols.size() == 1 ? 1 : 0;
        // The candidate nearest the model's answer; in the domain it is the only one.
        double best = 1e300;
        for (const auto& p : sols)
          best = std::min(best, std::max(std::abs(p[0] - f[4]), std::abs(p[1] - f[5])) /
                                    std::max({std::abs(f[4]), std::abs(f[5]), 1e-3}));
        worst = std::max(worst, best);
      }
      INFO("worst relative difference to the rejected route: " << worst);
      CHECK(worst <= 1e-9);
      CHECK(unique == 5000);  // D < 0: (18) has exactly one solution
    }
  }
}

TEST_CASE("Where D > 0 (18) has two solutions or none: the model's domain excludes it") {
  // Heavy payload swung far along y: B2 > C2, so D = C1^2 (B2^2 - C2^2) > 0.
  Params p;
  p.m_load = 2.0 * p.m_cart;
  const CraneModel model(p);
  CraneData d;
  Vec8 x = Vec8::Zero();
  x[3] = 0.9;
  REQUIRE(auxRef(p, x, Vec2(0.0, 0.0)).B2 > auxRef(p, x, Vec2(0.0, 0.0)).C2);
  // A2 < 0 (u_y pulls against gravity's share): N1 > 0, both roots of (23) admissible.
  const Vec2 u_two(0.0, -20.0);
  CHECK(rejectedRoute(auxRef(p, x, u_two), 1e-9).size() == 2);
  CHECK(model.tryCalc(d, x, u_two).condition == crane3d::DomainCondition::degenerate_system);
  // A2 > 0: N1 < 0, both roots negative, no solution.
  const Vec2 u_none(0.0, 0.0);
  CHECK(rejectedRoute(auxRef(p, x, u_none), 1e-6).empty());
  CHECK(model.tryCalc(d, x, u_none).condition == crane3d::DomainCondition::degenerate_system);
  // A large u_x makes N2 < 0: no real root.
  const Vec2 u_complex(100.0, 0.0);
  CHECK(rejectedRoute(auxRef(p, x, u_complex), 1e-6).empty());
  CHECK(model.tryCalc(d, x, u_complex).condition ==
        crane3d::DomainCondition::negative_discriminant);
}

TEST_CASE("Near D = 0 the root of (23) keeps full precision") {
  // Heavy payload swung along y until D = C1^2 (B2^2 - C2^2) is nearly 0 from below,
  // with u_y against the swing so that N1 > 0: the printed (N1 - C1 C2 sqrt N2) / D then
  // subtracts nearly equal numbers.
  Params p;
  p.m_load = 2.0 * p.m_cart;
  const CraneModel model(p);
  for (double eps : {1e-6, 1e-9}) {
    Vec8 x = Vec8::Zero();
    x[3] = std::asin(std::sqrt(p.m_cart / p.m_load * (1 - eps)));
    const Vec2 u(0.0, -20.0);
    const Aux a = auxRef(p, x, u);
    const Vec8 f = evalF(model, x, u);
    INFO("eps = " << eps);
    CHECK(residual18(a, f[4], f[5]) <= 1e-12);
    // the same numbers through the printed form lose digits: the test can tell
    const double C1 = a.C1, C2 = a.C2;
    const double N1 = -(a.A1 * a.B1 * C2 * C2 + a.A2 * a.B2 * C1 * C1);
    const double E = a.A1 * a.B2 - a.A2 * a.B1;
    const double N2 = a.A1 * a.A1 * C2 * C2 + a.A2 * a.A2 * C1 * C1 - E * E;
    const double D = a.B1 * a.B1 * C2 * C2 + a.B2 * a.B2 * C1 * C1 - C1 * C1 * C2 * C2;
    const double R = (N1 - C1 * C2 * std::sqrt(N2)) / D;
    CHECK(residual18(a, (a.A1 + a.B1 * R) / C1, (a.A2 + a.B2 * R) / C2) > 1e-11);
  }
}
