// Kept for one release: this header moved to crane3d/identification/measurements.hpp
// (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/measurements.hpp moved to crane3d/identification/measurements.hpp"
#endif
#include "crane3d/identification/measurements.hpp"
