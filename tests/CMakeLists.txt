find_package(Catch2 2 REQUIRED)
include(Catch)

# Catch2's main, compiled once for every test program (it is as costly as a test file)
add_library(crane3d_test_main OBJECT main.cpp)
target_link_libraries(crane3d_test_main PRIVATE Catch2::Catch2)

add_executable(crane3d_tests
  test_solution.cpp test_derivatives.cpp test_linear.cpp test_domain.cpp
  test_errata.cpp test_sensors.cpp test_params.cpp)
target_link_libraries(crane3d_tests PRIVATE crane3d::crane3d crane3d_warnings Catch2::Catch2
  crane3d_test_main)
catch_discover_tests(crane3d_tests)

# the core without SUNDIALS (crane3d::crane3d alone): explicit methods, ensembles, EKF, MPC,
# and the CVODES methods as a named error; built in every configuration
add_executable(crane3d_core_tests test_core_only.cpp test_models.cpp test_models_mpc.cpp
                                 test_control_parts.cpp test_fixed_step.cpp)
target_link_libraries(crane3d_core_tests PRIVATE crane3d::crane3d crane3d_warnings Catch2::Catch2
  crane3d_test_main)
catch_discover_tests(crane3d_core_tests)

if(CRANE3D_WITH_CVODES)
  add_executable(crane3d_cvodes_tests test_cvodes.cpp test_erk.cpp test_measurements.cpp
                                     test_ensemble.cpp test_mpc.cpp test_models.cpp
                                     test_old_headers.cpp)
  target_link_libraries(crane3d_cvodes_tests PRIVATE crane3d::cvodes crane3d_warnings Catch2::Catch2
  crane3d_test_main)
  catch_discover_tests(crane3d_cvodes_tests)
endif()

# the closed loop (crane3d/closed_loop.hpp): its own target; its references run on CVODES
if(CRANE3D_WITH_CVODES)
  add_executable(crane3d_closed_loop_tests test_closed_loop.cpp)
  target_link_libraries(crane3d_closed_loop_tests PRIVATE crane3d::cvodes crane3d_warnings
    Catch2::Catch2 crane3d_test_main)
  catch_discover_tests(crane3d_closed_loop_tests)
endif()
