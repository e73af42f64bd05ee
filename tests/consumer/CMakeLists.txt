# A project outside crane3d's build that uses only the installed package.
cmake_minimum_required(VERSION 3.16)
project(crane3d_consumer LANGUAGES CXX)
find_package(crane3d 0.1 CONFIG REQUIRED COMPONENTS cvodes)
add_executable(crane3d_consumer main.cpp)
target_link_libraries(crane3d_consumer PRIVATE crane3d::crane3d)
add_executable(crane3d_consumer_gradient gradient.cpp)
target_link_libraries(crane3d_consumer_gradient PRIVATE crane3d::cvodes)
