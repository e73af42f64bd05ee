// Kept for one release: this header moved to crane3d/sim/cvodes/integrator.hpp (docs/layout.md).
#pragma once
#if defined(CRANE3D_WARN_OLD_HEADERS)
#warning "crane3d/integration/cvodes_integrator.hpp moved to crane3d/sim/cvodes/integrator.hpp"
#endif
#include "crane3d/sim/cvodes/integrator.hpp"
