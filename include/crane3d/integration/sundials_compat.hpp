// Kept for one release: this header moved to crane3d/sim/cvodes/sundials_compat.hpp
// (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/sundials_compat.hpp moved to crane3d/sim/cvodes/sundials_compat.hpp"
#endif
#include "crane3d/sim/cvodes/sundials_compat.hpp"
