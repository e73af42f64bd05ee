// Kept for one release: this header moved to crane3d/sim/ensemble.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/ensemble.hpp moved to crane3d/sim/ensemble.hpp"
#endif
#include "crane3d/sim/ensemble.hpp"
