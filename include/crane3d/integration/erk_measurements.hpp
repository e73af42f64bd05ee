// Kept for one release: this header moved to crane3d/identification/erk.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/erk_measurements.hpp moved to crane3d/identification/erk.hpp"
#endif
#include "crane3d/identification/erk.hpp"
