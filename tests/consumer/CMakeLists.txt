# A project outside crane3d's build that uses only the installed package: the core alone
# (the model and the MPC, no SUNDIALS), and the CVODES component where it was installed.
cmake_minimum_required(VERSION 3.16)
project(crane3d_consumer LANGUAGES CXX)
find_package(crane3d 0.1 CONFIG REQUIRED OPTIONAL_COMPONENTS cvodes)
add_executable(crane3d_consumer main.cpp)
target_link_libraries(crane3d_consumer PRIVATE crane3d::crane3d)
add_executable(crane3d_consumer_mpc mpc.cpp)
target_link_libraries(crane3d_consumer_mpc PRIVATE crane3d::crane3d)
if(crane3d_cvodes_FOUND)
  add_executable(crane3d_consumer_gradient gradient.cpp)
  target_link_libraries(crane3d_consumer_gradient PRIVATE crane3d::cvodes)
endif()
