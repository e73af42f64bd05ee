// Kept for one release: this header moved to crane3d/sim/scenarios.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/scenarios.hpp moved to crane3d/sim/scenarios.hpp"
#endif
#include "crane3d/sim/scenarios.hpp"
