// The previous release's include paths still compile and give the same names (forwarding
// headers, docs/layout.md).
#include <catch2/catch.hpp>
#include <type_traits>

#include "crane3d/batch.hpp"
#include "crane3d/closed_loop.hpp"
#include "crane3d/cost.hpp"
#include "crane3d/ekf.hpp"
#include "crane3d/ensemble.hpp"
#include "crane3d/errors.hpp"
#include "crane3d/integrate.hpp"
#include "crane3d/integration/cvodes_callbacks.hpp"
#include "crane3d/integration/cvodes_handles.hpp"
#include "crane3d/integration/cvodes_integrator.hpp"
#include "crane3d/integration/cvodes_sensitivity.hpp"
#include "crane3d/integration/erk.hpp"
#include "crane3d/integration/erk_measurements.hpp"
#include "crane3d/integration/erk_tableaus.hpp"
#include "crane3d/integration/measurement_types.hpp"
#include "crane3d/integration/sundials_compat.hpp"
#include "crane3d/integration/types.hpp"
#include "crane3d/measurements.hpp"
#include "crane3d/model.hpp"
#include "crane3d/mpc.hpp"
#include "crane3d/params.hpp"
#include "crane3d/scenarios.hpp"
#include "crane3d/sensors.hpp"
#include "crane3d/sundials_fixed.hpp"

TEST_CASE("old include paths: the forwarding headers give the same names", "[layout]") {
  // one name from each layer, reached through the old paths only; compared as types, so
  // that this file does not instantiate the integrators again (they are the costly part of
  // every test file's compile)
  STATIC_REQUIRE(std::is_same_v<crane3d::Stepper, crane3d::StepperOf<crane3d::CraneModel>>);
  STATIC_REQUIRE(std::is_same_v<crane3d::Ekf, crane3d::EkfOf<crane3d::CraneModel>>);
  STATIC_REQUIRE(std::is_same_v<crane3d::Trajectory, crane3d::TrajectoryOf<crane3d::CraneModel>>);
  STATIC_REQUIRE(std::is_class_v<crane3d::Mpc>);
  STATIC_REQUIRE(std::is_class_v<crane3d::detail::Session>);
  const crane3d::CraneModel model;
  CHECK(model.params().vector().size() == crane3d::CraneModel::np);
  CHECK(crane3d::erk::Dop853Tableau::kStages == 12);
}
