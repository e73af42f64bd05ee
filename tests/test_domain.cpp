// Bad input: every domain violation and every invalid parameter gives its named error,
// with the offending values, and never a NaN from a checked call.
#include <catch2/catch.hpp>
#include <limits>

#include "support.hpp"

using namespace testing;
using crane3d::DomainCondition;

namespace {

DomainCondition conditionOf(const CraneModel& model, const Vec8& x, const Vec2& u) {
  CraneData d;
  const crane3d::DomainStatus st = model.tryCalcDiff(d, x, u);
  // the throwing form must agree with the status form
  try {
    model.calcChecked(d, x, u);
    model.calcDiffChecked(d, x, u);
    CHECK(st.ok());
  } catch (const crane3d::DomainError& e) {
    CHECK(e.condition() == st.condition);
    CHECK(std::string(e.what()).find(crane3d::conditionName(st.condition)) == 0);
  }
  if (st.ok()) {
    CHECK(d.f.allFinite());
    CHECK(d.df_dx.allFinite());
  }
  return st.condition;
}

}  // namespace

TEST_CASE("Each domain violation is named") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const CraneModel model;
  Vec8 x = Vec8::Zero();
  Vec2 u(1.0, 2.0);
  CHECK(conditionOf(model, x, u) == DomainCondition::ok);

  Vec8 xb = x;
  xb[5] = nan;
  CHECK(conditionOf(model, xb, u) == DomainCondition::non_finite_state);
  CraneData d;
  CHECK(model.tryCalc(d, xb, u).values[0] == 5);

  CHECK(conditionOf(model, x, Vec2(inf, 0)) == DomainCondition::non_finite_control);

  xb = x;
  xb[2] = 1.6;
  CHECK(conditionOf(model, xb, u) == DomainCondition::angle_out_of_range);
  CHECK(model.tryCalc(d, xb, u).values[0] == 1.6);
  xb[2] = -2.0;
  CHECK(conditionOf(model, xb, u) == DomainCondition::angle_out_of_range);

  xb = x;
  xb[2] = 0.8;
  xb[3] = 0.8;  // sin^2 0.8 = 0.515 each
  CHECK(conditionOf(model, xb, u) == DomainCondition::rope_horizontal);
  CHECK(model.tryCalc(d, xb, u).values[0] == Approx(2 * std::pow(std::sin(0.8), 2)));

  Params heavy;
  heavy.m_load = 2 * heavy.m_cart;
  const CraneModel mh(heavy);
  xb = x;
  xb[3] = 0.9;
  CHECK(conditionOf(mh, xb, Vec2(0, -20)) == DomainCondition::degenerate_system);
  CHECK(mh.tryCalc(d, xb, Vec2(0, -20)).values[0] > 0);
  CHECK(conditionOf(mh, xb, Vec2(100, 0)) == DomainCondition::negative_discriminant);
  CHECK(mh.tryCalc(d, xb, Vec2(100, 0)).values[0] < 0);
  // the same angle is fine with the lab payload
  CHECK(conditionOf(model, xb, Vec2(0, -20)) == DomainCondition::ok);

  CHECK(conditionOf(model, x, Vec2(1e200, 1e200)) == DomainCondition::non_finite_result);
}

TEST_CASE("Status messages carry the offending values") {
  const CraneModel model;
  CraneData d;
  Vec8 x = Vec8::Zero();
  x[3] = 1.75;
  const std::string msg = model.tryCalc(d, x, Vec2::Zero()).message();
  CHECK(msg.find("angle_out_of_range") == 0);
  CHECK(msg.find("1.75") != std::string::npos);
}

TEST_CASE("Invalid parameters are rejected by name") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    const char* field;
    double Params::*member;
    double value;
  };
  const Case cases[] = {
      {"m_cart", &Params::m_cart, 0.0},
      {"m_bridge", &Params::m_bridge, -1.0},
      {"m_load", &Params::m_load, 0.0},
      {"rope_length", &Params::rope_length, nan},
      {"g", &Params::g, -9.81},
      {"c_x", &Params::c_x, -1.0},
      {"fc_y", &Params::fc_y, -0.5},
      {"v_eps", &Params::v_eps, 0.0},
      {"gain_x", &Params::gain_x, 0.0},
      {"emf_y", &Params::emf_y, -2.0},
      {"inertia_x", &Params::inertia_x, -0.1},
      {"rotor_fc_y", &Params::rotor_fc_y, nan},
  };
  for (const Case& c : cases) {
    Params p;
    p.*(c.member) = c.value;
    INFO(c.field);
    try {
      CraneModel model(p);
      FAIL("accepted an invalid " << c.field);
    } catch (const crane3d::ParameterError& e) {
      CHECK(e.field() == c.field);
      CHECK(std::string(e.what()).find(c.field) != std::string::npos);
    }
  }
  // a failed setParams leaves the model as it was
  CraneModel model;
  Params bad;
  bad.m_load = -1;
  CHECK_THROWS_AS(model.setParams(bad), crane3d::ParameterError);
  CHECK(model.params().m_load == 1.0);
}
