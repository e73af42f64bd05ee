// crane3d: the integration layer with every back end (CVODES and the explicit
// Runge-Kutta methods). Kept under this name for the crane3d::cvodes CMake component;
// see crane3d/integrate.hpp for the API. Projects without SUNDIALS can include
// crane3d/integration/erk.hpp alone.
#pragma once

#include "crane3d/integrate.hpp"
