// Kept for one release: this header moved to crane3d/model/batch.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/batch.hpp moved to crane3d/model/batch.hpp"
#endif
#include "crane3d/model/batch.hpp"
