// Kept for one release: this header moved to crane3d/model/params.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/params.hpp moved to crane3d/model/params.hpp"
#endif
#include "crane3d/model/params.hpp"
