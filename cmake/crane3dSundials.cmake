# Finding SUNDIALS for crane3d::cvodes, the same way in crane3d's own build and in the
# installed package (crane3dConfig.cmake includes this file from its own directory).
#
# crane3d_find_sundials([REQUIRED])
#   Finds SUNDIALS 6.4 or later of 6.x, or 7.x, as CMake package SUNDIALS (CONFIG mode), and
#   defines the imported target crane3d::sundials: CVODES, the serial vector and the dense
#   matrix and linear solver, each as the package's shared library where it has one, else
#   its static one (a static-only install, such as the one inside the sundials4py wheel,
#   has the _static targets only). Sets CRANE3D_SUNDIALS_FOUND and, when SUNDIALS is
#   missing or unsuitable, CRANE3D_SUNDIALS_MESSAGE; once found, CRANE3D_SUNDIALS_LINKAGE
#   (shared or static) and CRANE3D_SUNDIALS_PYTHON (a build for the Python module, see
#   below). Without REQUIRED it fails quietly.
#
# A static SUNDIALS built for its Python module (the wheel's) leaves a few clean-up functions
# undefined: crane3d::sundials then brings no-op definitions of them as a source of its own
# (sundials_python_hooks.cpp, next to this file, says why that is safe).
#
# Why two searches: the version files differ between SUNDIALS releases. 6.x's accepts a
# request of its own major version only (SameMajorVersion), so asking for 6.4 never finds
# 7.x there, while 7.9's accepts any lower request; asking for 7 and then for 6.4 finds
# either, whichever rule the installed one follows.
set(_crane3d_sundials_module_dir "${CMAKE_CURRENT_LIST_DIR}")

macro(crane3d_find_sundials)
  set(_crane3d_sundials_components cvodes nvecserial sunmatrixdense sunlinsoldense)
  set(CRANE3D_SUNDIALS_FOUND FALSE)
  set(CRANE3D_SUNDIALS_MESSAGE "")
  if(SUNDIALS_DIR AND EXISTS "${SUNDIALS_DIR}/SUNDIALSConfig.cmake")
    # one chosen with SUNDIALS_DIR is the one taken: a search for a version it does not have
    # would go on to other places and might take another SUNDIALS there; its version is
    # checked below instead
    find_package(SUNDIALS CONFIG QUIET COMPONENTS ${_crane3d_sundials_components})
  else()
    find_package(SUNDIALS 7 CONFIG QUIET COMPONENTS ${_crane3d_sundials_components})
    if(NOT SUNDIALS_FOUND)
      if("${ARGN}" STREQUAL "REQUIRED")
        find_package(SUNDIALS 6.4 CONFIG REQUIRED COMPONENTS ${_crane3d_sundials_components})
      else()
        find_package(SUNDIALS 6.4 CONFIG QUIET COMPONENTS ${_crane3d_sundials_components})
      endif()
    endif()
  endif()
  if(NOT SUNDIALS_FOUND)
    set(CRANE3D_SUNDIALS_MESSAGE
      "SUNDIALS 6.4+ or 7.x (CVODES, nvecserial, sunmatrixdense, sunlinsoldense) not found")
    if(SUNDIALS_DIR)
      string(APPEND CRANE3D_SUNDIALS_MESSAGE " in SUNDIALS_DIR=${SUNDIALS_DIR}")
    endif()
  elseif(SUNDIALS_VERSION VERSION_LESS 6.4 OR SUNDIALS_VERSION VERSION_GREATER_EQUAL 8)
    # a later major version may change the C API again; the headers refuse it too
    string(CONCAT CRANE3D_SUNDIALS_MESSAGE "SUNDIALS ${SUNDIALS_VERSION} found in "
      "${SUNDIALS_DIR}: crane3d::cvodes supports SUNDIALS 6.4+ and 7.x")
  elseif(TARGET crane3d::sundials)
    set(CRANE3D_SUNDIALS_FOUND TRUE)
  else()
    set(_crane3d_sundials_libs "")
    foreach(_crane3d_c IN LISTS _crane3d_sundials_components)
      if(TARGET SUNDIALS::${_crane3d_c}_shared)
        list(APPEND _crane3d_sundials_libs SUNDIALS::${_crane3d_c}_shared)
      elseif(TARGET SUNDIALS::${_crane3d_c}_static)
        list(APPEND _crane3d_sundials_libs SUNDIALS::${_crane3d_c}_static)
      elseif(TARGET SUNDIALS::${_crane3d_c})
        list(APPEND _crane3d_sundials_libs SUNDIALS::${_crane3d_c})
      else()
        string(CONCAT CRANE3D_SUNDIALS_MESSAGE "SUNDIALS ${SUNDIALS_VERSION} in "
          "${SUNDIALS_DIR} has no target for ${_crane3d_c}")
      endif()
    endforeach()
    if(CRANE3D_SUNDIALS_MESSAGE STREQUAL "")
      add_library(crane3d::sundials INTERFACE IMPORTED)
      set_property(TARGET crane3d::sundials PROPERTY
        INTERFACE_LINK_LIBRARIES ${_crane3d_sundials_libs})
      list(GET _crane3d_sundials_libs 0 _crane3d_c)
      get_target_property(_crane3d_type ${_crane3d_c} TYPE)
      get_target_property(_crane3d_inc ${_crane3d_c} INTERFACE_INCLUDE_DIRECTORIES)
      set(_crane3d_python FALSE)
      if(_crane3d_type STREQUAL "STATIC_LIBRARY" AND _crane3d_inc)
        foreach(_crane3d_dir IN LISTS _crane3d_inc)
          if(EXISTS "${_crane3d_dir}/sundials/sundials_config.h")
            file(STRINGS "${_crane3d_dir}/sundials/sundials_config.h" _crane3d_python
              REGEX "^#define SUNDIALS_ENABLE_PYTHON")
            break()
          endif()
        endforeach()
      endif()
      if(_crane3d_python)
        set_property(TARGET crane3d::sundials PROPERTY
          INTERFACE_SOURCES "${_crane3d_sundials_module_dir}/sundials_python_hooks.cpp")
        set(CRANE3D_SUNDIALS_PYTHON TRUE)
      else()
        set(CRANE3D_SUNDIALS_PYTHON FALSE)
      endif()
      if(_crane3d_type STREQUAL "STATIC_LIBRARY")
        set(CRANE3D_SUNDIALS_LINKAGE static)
      else()
        set(CRANE3D_SUNDIALS_LINKAGE shared)
      endif()
      set(CRANE3D_SUNDIALS_FOUND TRUE)
      unset(_crane3d_type)
      unset(_crane3d_inc)
      unset(_crane3d_dir)
      unset(_crane3d_python)
    endif()
    unset(_crane3d_sundials_libs)
    unset(_crane3d_c)
  endif()
  if(NOT CRANE3D_SUNDIALS_FOUND AND "${ARGN}" STREQUAL "REQUIRED")
    message(FATAL_ERROR "crane3d: ${CRANE3D_SUNDIALS_MESSAGE}")
  endif()
  unset(_crane3d_sundials_components)
endmacro()
