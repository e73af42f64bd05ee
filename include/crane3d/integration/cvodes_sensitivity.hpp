// Kept for one release: this header moved to crane3d/sim/cvodes/sensitivity.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/cvodes_sensitivity.hpp moved to crane3d/sim/cvodes/sensitivity.hpp"
#endif
#include "crane3d/sim/cvodes/sensitivity.hpp"
