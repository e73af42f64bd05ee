// crane3d: the integration layer with every back end (CVODES and the explicit
// Runge-Kutta methods). Kept under this name for the crane3d::cvodes CMake component;
// see crane3d/sim/integrate.hpp for the API. Without SUNDIALS (a program that links
// crane3d::crane3d only), crane3d/sim/integrate.hpp gives the explicit methods alone.
#pragma once

#include "crane3d/sim/integrate.hpp"
