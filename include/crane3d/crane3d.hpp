// crane3d: umbrella header of the dynamics core (header-only, needs Eigen only).
#pragma once

#include "crane3d/model/crane.hpp"
#include "crane3d/model/errors.hpp"
#include "crane3d/model/params.hpp"
#include "crane3d/model/sensors.hpp"
