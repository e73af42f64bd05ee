// Kept for one release: this header moved to crane3d/control/closed_loop.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/closed_loop.hpp moved to crane3d/control/closed_loop.hpp"
#endif
#include "crane3d/control/closed_loop.hpp"
