// Kept for one release: this header moved to crane3d/sim/integrate.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integrate.hpp moved to crane3d/sim/integrate.hpp"
#endif
#include "crane3d/sim/integrate.hpp"
