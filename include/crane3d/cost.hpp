// Kept for one release: this header moved to crane3d/sim/cost.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/cost.hpp moved to crane3d/sim/cost.hpp"
#endif
#include "crane3d/sim/cost.hpp"
