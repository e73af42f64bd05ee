// Kept for one release: this header moved to crane3d/control/mpc.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/mpc.hpp moved to crane3d/control/mpc.hpp"
#endif
#include "crane3d/control/mpc.hpp"
