cmake_minimum_required(VERSION 3.16)
project(crane3d VERSION 0.1.0 LANGUAGES CXX)

# Tests, benchmarks and examples only when crane3d is the project being built,
# never when it is pulled into another build with add_subdirectory.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(CRANE3D_TOP_LEVEL ON)
else()
  set(CRANE3D_TOP_LEVEL OFF)
endif()
option(CRANE3D_BUILD_TESTS "Build the Catch2 tests" ${CRANE3D_TOP_LEVEL})
option(CRANE3D_BUILD_BENCH "Build the Google Benchmark suite" ${CRANE3D_TOP_LEVEL})
option(CRANE3D_BUILD_APPS "Build the programs under src/" ${CRANE3D_TOP_LEVEL})
option(CRANE3D_WITH_CVODES "Build and install the CVODES integration layer (crane3d::cvodes)" ON)
option(CRANE3D_BUILD_PYTHON "Build the Python module crane3d._core (pip install . sets it)" OFF)
# .ci/sanitize.sh turns these on in a build directory of its own; never in the Release build
# that valgrind checks (ASan and valgrind cannot share a binary).
option(CRANE3D_SANITIZE "Build this project's targets with AddressSanitizer and UBSan" OFF)
option(CRANE3D_BUILD_FUZZ "Build the fuzz target tests/fuzz (always sanitized; needs CVODES)" OFF)
# A wheel carries the Python package only, not the C++ headers and CMake files.
if(SKBUILD)
  set(_crane3d_install_default OFF)
else()
  set(_crane3d_install_default ON)
endif()
option(CRANE3D_INSTALL "Install the C++ headers and the CMake package" ${_crane3d_install_default})

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# A build from pip (SKBUILD): scikit-build-core puts the build environment's site-packages on
# CMAKE_PREFIX_PATH, where the build requirements' CMake packages are, though not where
# CMake looks for them: cmeel-eigen keeps Eigen's in cmeel.prefix/, and sundials4py its
# SUNDIALS in lib64/, which CMake does not search on Debian and its derivatives. The
# requirement's SUNDIALS (static) is taken unless the build is given another with
# SUNDIALS_DIR or SUNDIALS_ROOT (the system's, say).
if(SKBUILD)
  foreach(_crane3d_p IN LISTS CMAKE_PREFIX_PATH)
    if(IS_DIRECTORY "${_crane3d_p}/cmeel.prefix")
      list(APPEND CMAKE_PREFIX_PATH "${_crane3d_p}/cmeel.prefix")
    endif()
    # a SUNDIALS_DIR cached by an earlier build in this directory may have gone with that
    # build's isolated environment: it is replaced then, and kept while it is there
    if(EXISTS "${_crane3d_p}/lib64/cmake/sundials/SUNDIALSConfig.cmake"
       AND NOT (SUNDIALS_DIR AND EXISTS "${SUNDIALS_DIR}/SUNDIALSConfig.cmake")
       AND NOT DEFINED SUNDIALS_ROOT AND NOT DEFINED ENV{SUNDIALS_ROOT}
       AND NOT DEFINED ENV{SUNDIALS_DIR})
      set(SUNDIALS_DIR "${_crane3d_p}/lib64/cmake/sundials" CACHE PATH "SUNDIALS' CMake package"
        FORCE)
    endif()
  endforeach()
  unset(_crane3d_p)
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
get_target_property(CRANE3D_EIGEN_INCLUDE_DIR Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
list(GET CRANE3D_EIGEN_INCLUDE_DIR 0 CRANE3D_EIGEN_INCLUDE_DIR)
message(STATUS "crane3d: Eigen ${Eigen3_VERSION} from ${CRANE3D_EIGEN_INCLUDE_DIR}")
find_package(Threads REQUIRED)  # crane3d/batch.hpp: batches and ensembles on threads

# --- the header-only core -----------------------------------------------------------
add_library(crane3d INTERFACE)
add_library(crane3d::crane3d ALIAS crane3d)
target_include_directories(crane3d INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(crane3d INTERFACE Eigen3::Eigen Threads::Threads)
target_compile_features(crane3d INTERFACE cxx_std_17)

# --- the CVODES integration layer (header-only too; links SUNDIALS) --------------------
if(CRANE3D_WITH_CVODES)
  include(cmake/crane3dSundials.cmake)
  crane3d_find_sundials()
  if(NOT CRANE3D_SUNDIALS_FOUND)
    if(SKBUILD)
      string(CONCAT _crane3d_hint "On CPython 3.12+ for Linux x86_64 a build by pip fetches "
        "SUNDIALS 7 itself (the sundials4py requirement); here, install SUNDIALS (Debian: "
        "apt-get install libsundials-dev) or give one: SUNDIALS_ROOT=<its prefix> pip install "
        "..., or pip's -Ccmake.define.SUNDIALS_DIR=<the directory of SUNDIALSConfig.cmake>.")
    else()
      string(CONCAT _crane3d_hint "Install SUNDIALS (Debian: apt-get install libsundials-dev), "
        "give one with -DSUNDIALS_DIR=<the directory of SUNDIALSConfig.cmake>, or configure "
        "with -DCRANE3D_WITH_CVODES=OFF for the core without CVODES.")
    endif()
    message(FATAL_ERROR "crane3d: ${CRANE3D_SUNDIALS_MESSAGE}. ${_crane3d_hint}")
  endif()
  # which SUNDIALS this is, as the build's log shows it (a wheel's own says where its solver
  # came from); SUNDIALS_DIR and SUNDIALS_ROOT are CMake's own ways of choosing one
  if(CRANE3D_SUNDIALS_PYTHON)
    set(_crane3d_origin "the sundials4py wheel's")
  else()
    set(_crane3d_origin "a")
  endif()
  message(STATUS "crane3d: CVODES from ${_crane3d_origin} SUNDIALS ${SUNDIALS_VERSION}, "
    "${CRANE3D_SUNDIALS_LINKAGE} libraries, in ${SUNDIALS_DIR}")
  unset(_crane3d_origin)
  add_library(crane3d_cvodes INTERFACE)
  add_library(crane3d::cvodes ALIAS crane3d_cvodes)
  set_target_properties(crane3d_cvodes PROPERTIES EXPORT_NAME cvodes)
  # crane3d::sundials (cmake/crane3dSundials.cmake) rather than SUNDIALS' own names: the
  # installed package defines it again from whatever SUNDIALS the consumer has (shared or
  # static), which the exported target then links
  target_link_libraries(crane3d_cvodes INTERFACE crane3d crane3d::sundials)
  # what turns on the bdf / adams back end in the headers (crane3d/integrate.hpp): every
  # translation unit of a program sees the same headers only if all of them link
  # crane3d::cvodes, or none does
  target_compile_definitions(crane3d_cvodes INTERFACE CRANE3D_HAS_CVODES=1)
endif()

if(CRANE3D_SANITIZE)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    message(FATAL_ERROR "CRANE3D_SANITIZE needs GCC or Clang")
  endif()
  # float-cast-overflow: part of -fsanitize=undefined in Clang but not in GCC.
  set(CRANE3D_SANITIZER_FLAGS -fsanitize=address,undefined,float-cast-overflow
    -fno-sanitize-recover=undefined,float-cast-overflow -fno-omit-frame-pointer)
  add_compile_options(${CRANE3D_SANITIZER_FLAGS})
  # GCC's instrumentation makes -Wmaybe-uninitialized fire inside libstdc++ (std::regex,
  # through Catch2's main); the uninstrumented Release build keeps the warning.
  add_compile_options($<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  add_link_options(${CRANE3D_SANITIZER_FLAGS})
endif()

# Warnings for this project's own targets (not imposed on consumers).
add_library(crane3d_warnings INTERFACE)
target_compile_options(crane3d_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion>)

if(CRANE3D_INSTALL)
  install(DIRECTORY include/crane3d DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS crane3d EXPORT crane3dTargets)
  set(CRANE3D_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/crane3d)
  install(EXPORT crane3dTargets NAMESPACE crane3d:: DESTINATION ${CRANE3D_CMAKE_DIR})
  if(CRANE3D_WITH_CVODES)
    install(TARGETS crane3d_cvodes EXPORT crane3dCvodesTargets)
    install(EXPORT crane3dCvodesTargets NAMESPACE crane3d:: DESTINATION ${CRANE3D_CMAKE_DIR})
  endif()
  configure_package_config_file(cmake/crane3dConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/crane3dConfig.cmake
    INSTALL_DESTINATION ${CRANE3D_CMAKE_DIR})
  install(FILES cmake/crane3dSundials.cmake cmake/sundials_python_hooks.cpp
    DESTINATION ${CRANE3D_CMAKE_DIR})
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/crane3dConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES
    ${CMAKE_CURRENT_BINARY_DIR}/crane3dConfig.cmake
    ${CMAKE_CURRENT_BINARY_DIR}/crane3dConfigVersion.cmake
    DESTINATION ${CRANE3D_CMAKE_DIR})
endif()

# The FMU export (python/crane3d/fmu/) compiles the core when it runs: a wheel carries the
# headers inside the package, where it looks for them, and the Eigen the module was compiled
# with (its Eigen/ headers only), so that an FMU builds where no Eigen is installed and from
# the same Eigen as the module.
if(SKBUILD)
  install(DIRECTORY include/crane3d DESTINATION crane3d/include)
  install(DIRECTORY "${CRANE3D_EIGEN_INCLUDE_DIR}/Eigen" DESTINATION crane3d/include/eigen3)
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/EIGEN_VERSION"
    "Eigen ${Eigen3_VERSION}'s headers, unmodified, the ones crane3d._core was compiled with; "
    "each file states its licence (MPL-2.0 for most)\n")
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/EIGEN_VERSION" DESTINATION crane3d/include/eigen3)
endif()

if(CRANE3D_BUILD_APPS)
  add_subdirectory(src)
endif()
if(CRANE3D_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CRANE3D_BUILD_FUZZ)
  if(NOT CRANE3D_WITH_CVODES)
    message(FATAL_ERROR "CRANE3D_BUILD_FUZZ needs CRANE3D_WITH_CVODES")
  endif()
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
if(CRANE3D_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(CRANE3D_BUILD_PYTHON)
  add_subdirectory(bindings)
  # A static SUNDIALS stays private to the module: its symbols are not exported, so another
  # SUNDIALS in the same process (sundials4py's, a host program's) neither takes the
  # module's calls nor is taken by them.
  if(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CRANE3D_SUNDIALS_LINKAGE STREQUAL "static")
    target_link_options(_core PRIVATE "LINKER:--exclude-libs,ALL")
  endif()
endif()
