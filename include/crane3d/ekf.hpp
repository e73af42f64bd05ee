// Kept for one release: this header moved to crane3d/control/ekf.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/ekf.hpp moved to crane3d/control/ekf.hpp"
#endif
#include "crane3d/control/ekf.hpp"
