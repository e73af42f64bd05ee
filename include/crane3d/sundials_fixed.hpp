// Kept for one release: this header moved to crane3d/sim/cvodes/sundials_fixed.hpp
// (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/sundials_fixed.hpp moved to crane3d/sim/cvodes/sundials_fixed.hpp"
#endif
#include "crane3d/sim/cvodes/sundials_fixed.hpp"
