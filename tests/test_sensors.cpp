// Sensor angles (4)-(5) and the payload position (10): relations checked directly,
// Jacobians against AD.
#include <catch2/catch.hpp>
#include <limits>

#include "support.hpp"

using namespace testing;
using AD2 = Eigen::AutoDiffScalar<Eigen::Vector2d>;

TEST_CASE("alpha <-> beta satisfy (4) and invert each other, Jacobians by AD") {
  Sampler sampler(31);
  const CraneModel model;
  for (int k = 0; k < 1000; ++k) {
    const Sample s = sampler.draw(model);
    const double ax = s.x[2], ay = s.x[3];
    Eigen::Matrix2d Jb, Ja;
    const Eigen::Vector2d beta = crane3d::sensorFromState(ax, ay, &Jb);
    CHECK(std::sin(ax) == Approx(std::cos(ay) * std::sin(beta[0])).margin(1e-14));
    CHECK(beta[1] == ay);
    const Eigen::Vector2d alpha = crane3d::stateFromSensor(beta[0], beta[1], &Ja);
    CHECK(alpha[0] == Approx(ax).margin(1e-12));
    CHECK(alpha[1] == ay);
    CHECK(relErr(Ja * Jb, Eigen::Matrix2d::Identity()) < 1e-10);
    const auto bad = crane3d::sensorFromState(AD2(ax, 2, 0), AD2(ay, 2, 1));
    Eigen::Matrix2d Jad;
    Jad << bad[0].derivatives().transpose(), bad[1].derivatives().transpose();
    CHECK(relErr(Jb, Jad) < 1e-12);
    const auto aad = crane3d::stateFromSensor(AD2(beta[0], 2, 0), AD2(beta[1], 2, 1));
    Jad << aad[0].derivatives().transpose(), aad[1].derivatives().transpose();
    CHECK(relErr(Ja, Jad) < 1e-12);
  }
  CHECK_THROWS_AS(crane3d::sensorFromState(0.8, 0.8), crane3d::DomainError);
  CHECK_THROWS_AS(crane3d::stateFromSensor(1.6, 0.0), crane3d::DomainError);
}

TEST_CASE("The payload hangs one rope length below and beside the cart") {
  Sampler sampler(32);
  const CraneModel model;
  const double l = 0.5;
  using ADx = Eigen::AutoDiffScalar<Eigen::Matrix<double, 8, 1>>;
  for (int k = 0; k < 1000; ++k) {
    const Sample s = sampler.draw(model);
    Eigen::Matrix<double, 3, 8> J;
    const Eigen::Vector3d p = crane3d::payloadPosition(s.x, l, &J);
    const Eigen::Vector3d cart(s.x[0], s.x[1], 0.0);
    CHECK((p - cart).norm() == Approx(l).epsilon(1e-14));
    CHECK(p[2] < 0);
    CHECK(p[0] == Approx(s.x[0] + l * std::sin(s.x[2])).margin(1e-15));  // (10)
    Eigen::Matrix<ADx, 8, 1> xa;
    for (int i = 0; i < 8; ++i) xa[i] = ADx(s.x[i], 8, i);
    const auto pa = crane3d::payloadPosition(xa, ADx(l));
    Eigen::Matrix<double, 3, 8> Jad;
    for (int i = 0; i < 3; ++i) Jad.row(i) = pa[i].derivatives().transpose();
    CHECK(relErr(J, Jad) < 1e-12);
  }
}

TEST_CASE("Sensor angles stay finite up to the domain edge") {
  // s3 / c4 rounds to 1.0000000000000002 here, although sin^2 + sin^2 < 1: asin(s3 / c4)
  // was NaN
  const double ax = 0.522241668345064, ay = -1.0485546584498326;
  REQUIRE(std::sin(ax) * std::sin(ax) + std::sin(ay) * std::sin(ay) < 1.0);
  Eigen::Matrix2d J;
  const Eigen::Vector2d beta = crane3d::sensorFromState(ax, ay, &J);
  CHECK(std::isfinite(beta[0]));
  CHECK(J.allFinite());
  CHECK(std::sin(ax) == Approx(std::cos(ay) * std::sin(beta[0])).margin(1e-15));
  CHECK(crane3d::stateFromSensor(beta[0], beta[1])[0] == Approx(ax).margin(1e-12));
  // along the whole edge: the largest a_x inside the domain for each a_y
  int inside = 0;
  for (int k = 1; k < 2000; ++k) {
    const double y = -1.5 + 3.0 * k / 2000.0;
    double x = std::asin(std::cos(y));
    for (int step = 0; step < 4; ++step, x = std::nextafter(x, 0.0)) {
      const double ss = std::sin(x) * std::sin(x) + std::sin(y) * std::sin(y);
      if (!(ss < 1.0)) {
        CHECK_THROWS_AS(crane3d::sensorFromState(x, y), crane3d::DomainError);
        continue;
      }
      ++inside;
      const Eigen::Vector2d b = crane3d::sensorFromState(x, y);
      INFO("a = (" << x << ", " << y << ")");
      CHECK(std::isfinite(b[0]));
      CHECK(std::abs(b[0]) < 1.5707963267948966);
      CHECK_NOTHROW(crane3d::stateFromSensor(b[0], b[1]));  // the conversions compose
    }
  }
  CHECK(inside > 2000);
}

// Found by tests/fuzz: inputs at the edge of what the checks accept.
TEST_CASE("Sensors and payload position stay finite at the edge of the domain") {
  // ss rounds to just below 1 while sin(ax) / cos(ay) rounds to just above 1 in magnitude
  const double ax = -0.19332181281233632, ay = 1.3774745139825604;
  Eigen::Matrix2d J;
  const Eigen::Vector2d beta = crane3d::sensorFromState(ax, ay, &J);
  CHECK(beta.allFinite());
  CHECK(J.allFinite());
  CHECK(std::abs(beta[0]) <= 1.5707963267948966);

  Eigen::Matrix<double, 3, 8> Jp;
  crane3d::State x = crane3d::State::Zero();
  x[0] = std::nan("");
  CHECK_THROWS_AS(crane3d::payloadPosition(x, 0.5, &Jp), crane3d::DomainError);
  x[0] = 0.0;
  x[1] = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(crane3d::payloadPosition(x, 0.5, &Jp), crane3d::DomainError);
  x[1] = 1.7e308;
  x[3] = 1.5;  // l sin(a_y) added to a cart position near DBL_MAX overflows
  CHECK_THROWS_AS(crane3d::payloadPosition(x, 1e308, &Jp), crane3d::DomainError);
  x[1] = 0.0;
  x[2] = ax;
  x[3] = ay;  // l / cos(a) overflows for an absurd rope length at the edge
  CHECK_THROWS_AS(crane3d::payloadPosition(x, 1e305, &Jp), crane3d::DomainError);
  CHECK(crane3d::payloadPosition(x, 0.5, &Jp).allFinite());
  CHECK(Jp.allFinite());
}

TEST_CASE("tryCalcDiffParams reports an overflowing dF/dp that tryCalc cannot see") {
  crane3d::Params p;
  p.rope_length = 1e-300;
  const CraneModel model(p);
  crane3d::State x = crane3d::State::Zero();
  x[2] = 0.3;
  const Vec2 u(1.0, -1.0);
  CraneData d;
  REQUIRE(model.tryCalc(d, x, u));
  const crane3d::DomainStatus st = model.tryCalcDiffParams(d, x, u);
  CHECK(st.condition == crane3d::DomainCondition::non_finite_result);
  const CraneModel lab;
  CHECK(lab.tryCalcDiffParams(d, x, u));
  CHECK(d.df_dp.allFinite());
}
