// Kept for one release: this header moved to crane3d/sim/cvodes/callbacks.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/cvodes_callbacks.hpp moved to crane3d/sim/cvodes/callbacks.hpp"
#endif
#include "crane3d/sim/cvodes/callbacks.hpp"
