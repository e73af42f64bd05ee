// Kept for one release: this header moved to crane3d/sim/erk/tableaus.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/erk_tableaus.hpp moved to crane3d/sim/erk/tableaus.hpp"
#endif
#include "crane3d/sim/erk/tableaus.hpp"
