// Kept for one release: this header moved to crane3d/model/errors.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/errors.hpp moved to crane3d/model/errors.hpp"
#endif
#include "crane3d/model/errors.hpp"
