find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.12 CONFIG REQUIRED)

# No link-time optimisation (pybind11_add_module's default in Release): each binding file
# holds the C++ it calls, so LTO finds little to gain across them, and it made the link the
# longest step of every wheel's build.
set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
pybind11_add_module(_core MODULE
  module.cpp expose_errors.cpp expose_params.cpp expose_model.cpp expose_integration.cpp
  expose_mpc.cpp expose_ekf.cpp)
target_link_libraries(_core PRIVATE crane3d::cvodes crane3d_warnings)
# the one version string: project(VERSION) in the top-level CMakeLists.txt
target_compile_definitions(_core PRIVATE CRANE3D_VERSION="${PROJECT_VERSION}")
# pybind11 headers are third-party: keep our warning set off them
target_compile_options(_core PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wno-conversion -Wno-shadow>)
find_package(Threads REQUIRED)
target_link_libraries(_core PRIVATE Threads::Threads)
install(TARGETS _core LIBRARY DESTINATION crane3d)
