// crane3d._core: the Python face of the C++ core. NumPy in and out, batches of rows,
// C++ errors as Python exceptions with their data, and the GIL released around all C++
// work. Each part of the interface is exposed by its own translation unit.
#include "common.hpp"

#ifndef CRANE3D_VERSION
#error "CRANE3D_VERSION must be defined (from CMake's project(VERSION))"
#endif

PYBIND11_MODULE(_core, m) {
  m.doc() = "crane3d C++ core (see the crane3d package for the documented API)";
  m.attr("__version__") = CRANE3D_VERSION;
  bind::exposeErrors(m);
  bind::exposeParams(m);
  bind::exposeModel(m);
  bind::exposeIntegration(m);
  bind::exposeMpc(m);
  bind::exposeEkf(m);
}
