// Kept for one release: this header moved to crane3d/identification/types.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/measurement_types.hpp moved to crane3d/identification/types.hpp"
#endif
#include "crane3d/identification/types.hpp"
