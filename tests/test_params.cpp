// The field table of params.hpp and what is built from it: names and df_dp columns,
// vector()/setVector(), cast, equality, validation, friction names; the checked paths of
// dF/dp and the adjoint; the batch runner.
#include <algorithm>
#include <catch2/catch.hpp>
#include <limits>
#include <set>
#include <string>

#include "crane3d/model/batch.hpp"
#include "support.hpp"

using namespace testing;
using crane3d::FieldInfo;

TEST_CASE("The field table lists every field once, the identified ones in df_dp order") {
  const Params p;
  std::set<std::string> names;
  int next_index = 0, count = 0;
  crane3d::visitFields(p, [&](const FieldInfo& f, const double& v) {
    ++count;
    CHECK(names.insert(f.name).second);
    CHECK(std::string(f.unit).size() > 0);
    CHECK(std::isfinite(v));
    if (f.index >= 0) {
      CHECK(f.index == next_index);  // declaration order is ParamIndex order
      CHECK(std::string(crane3d::paramNames()[static_cast<std::size_t>(f.index)]) == f.name);
      ++next_index;
    }
  });
  CHECK(count == 18);
  CHECK(next_index == crane3d::kNp);
  // spot checks against the struct itself, so a table entry cannot point at another member
  CHECK(&p.field("m_load") == &p.m_load);
  CHECK(&p.field("rotor_fc_y") == &p.rotor_fc_y);
  CHECK(&p.field("g") == &p.g);
  CHECK(crane3d::paramNames()[crane3d::kRopeLength] == std::string("rope_length"));
  CHECK(crane3d::paramNames()[crane3d::kInertiaY] == std::string("inertia_y"));
}

TEST_CASE("vector(), setVector(), cast and equality come from the table") {
  Params p;
  Eigen::Matrix<double, crane3d::kNp, 1> v;
  for (int i = 0; i < crane3d::kNp; ++i) v[i] = 1.0 + i;
  p.setVector(v);
  CHECK(p.vector() == v);
  CHECK(p.m_cart == 1.0);
  CHECK(p.rope_length == 4.0);
  CHECK(p.rotor_fc_y == 16.0);
  CHECK(p.g == 9.81);  // not identified: untouched
  CHECK(p != Params());
  Params q = p;
  CHECK(q == p);
  q.v_eps = 0.02;
  CHECK(q != p);
  q = p;
  q.actuator = true;
  CHECK(q != p);
  const auto f = p.cast<float>();
  CHECK(f.rope_length == 4.0f);
  CHECK(f.g == 9.81f);
  CHECK(f.friction == p.friction);
  CHECK(f.cast<double>().m_load == p.m_load);
  CHECK(p.setField("c_y", 3.0));
  CHECK(p.c_y == 3.0);
  CHECK_FALSE(p.setField("mass", 3.0));
}

TEST_CASE("Friction names and field checks") {
  using crane3d::FrictionKind;
  for (FrictionKind k : {FrictionKind::none, FrictionKind::viscous, FrictionKind::coulomb_viscous})
    CHECK(crane3d::frictionFromName(crane3d::frictionName(k)) == k);
  CHECK_THROWS_AS(crane3d::frictionFromName("sticky"), crane3d::ParameterError);
  const FieldInfo pos{"a", "m", "", "", crane3d::Constraint::positive, -1};
  const FieldInfo nonneg{"b", "m", "", "", crane3d::Constraint::nonnegative, -1};
  CHECK_THROWS_AS(crane3d::checkField(pos, 0.0), crane3d::ParameterError);
  CHECK_NOTHROW(crane3d::checkField(nonneg, 0.0));
  CHECK_THROWS_AS(crane3d::checkField(nonneg, std::numeric_limits<double>::infinity()),
                  crane3d::ParameterError);
}

TEST_CASE("dF/dp and the adjoint are checked finite") {
  Params p;
  p.rope_length = 1e-155;
  const CraneModel model(p);
  CraneData d;
  Vec8 x = Vec8::Zero();
  x[2] = x[3] = x[4] = 0.1;
  const Vec2 u(1.0, 0.0);
  CHECK(model.tryCalc(d, x, u).ok());
  const auto st = model.tryCalcDiffParams(d, x, u);
  CHECK(st.condition == crane3d::DomainCondition::non_finite_result);
  CHECK(st.values[0] >= 8 * (8 + 1 + 2));

  const CraneModel lab;
  REQUIRE(lab.tryCalcDiff(d, x, u).ok());
  Vec8 lam = Vec8::Ones(), out;
  CHECK(lab.tryAdjointRhs(d, lam, Vec8::Zero(), out).ok());
  CHECK(relErr(out, Vec8(-(d.df_dx.transpose() * lam))) < 1e-15);
  lam[3] = std::numeric_limits<double>::quiet_NaN();
  auto s2 = lab.tryAdjointRhs(d, lam, Vec8::Zero(), out);
  CHECK(s2.condition == crane3d::DomainCondition::non_finite_costate);
  CHECK(s2.values[0] == 3);
  lam.setConstant(1e308);
  s2 = lab.tryAdjointRhs(d, lam, Vec8::Zero(), out);
  CHECK(s2.condition == crane3d::DomainCondition::non_finite_result);
}

TEST_CASE("Batches report their lowest failing row whatever the thread count") {
  namespace batch = crane3d::batch;
  const int before = batch::numThreads();
  const std::ptrdiff_t n = 50000;
  std::vector<int> seen(static_cast<std::size_t>(n), 0);
  for (int threads : {1, 2, 3, 8}) {
    batch::setNumThreads(threads);
    CHECK(batch::numThreads() == threads);
    CHECK(batch::threadsFor(n) == std::min<std::ptrdiff_t>(threads, n / batch::kMinRowsPerThread));
    CHECK(batch::threadsFor(10) == 1);
    std::fill(seen.begin(), seen.end(), 0);
    auto all = batch::forRows(n, [&](CraneData&, std::ptrdiff_t i) {
      ++seen[static_cast<std::size_t>(i)];
      return crane3d::DomainStatus{};
    });
    CHECK_FALSE(all);
    CHECK(std::count(seen.begin(), seen.end(), 1) == n);  // every row exactly once
    auto f = batch::forRows(n, [&](CraneData&, std::ptrdiff_t i) {
      crane3d::DomainStatus s;
      if (i == 30000 || i == 45000) s.condition = crane3d::DomainCondition::rope_horizontal;
      return s;
    });
    CHECK(f.row == 30000);
  }
  CHECK_THROWS_AS(batch::setNumThreads(-1), std::invalid_argument);
  batch::setNumThreads(0);
  CHECK(batch::numThreads() == batch::hardwareThreads());
  batch::setNumThreads(before == batch::hardwareThreads() ? 0 : before);
}
