# A closed-loop controller that uses crane3d as an installed package would:
#   cmake -S src/lqr_transfer -B build/lqr -DCMAKE_PREFIX_PATH=<crane3d prefix>
cmake_minimum_required(VERSION 3.16)
project(crane3d_lqr_transfer LANGUAGES CXX)
find_package(crane3d 0.1 CONFIG REQUIRED COMPONENTS cvodes)
add_executable(lqr_transfer main.cpp)
target_link_libraries(lqr_transfer PRIVATE crane3d::crane3d crane3d::cvodes)
