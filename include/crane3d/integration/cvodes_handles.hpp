// Kept for one release: this header moved to crane3d/sim/cvodes/handles.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/cvodes_handles.hpp moved to crane3d/sim/cvodes/handles.hpp"
#endif
#include "crane3d/sim/cvodes/handles.hpp"
