// crane3d: umbrella header of the dynamics core (header-only, needs Eigen only).
#pragma once

#include "crane3d/errors.hpp"
#include "crane3d/model.hpp"
#include "crane3d/params.hpp"
#include "crane3d/sensors.hpp"
