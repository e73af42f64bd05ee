add_executable(crane3d_eval crane3d_eval.cpp)
target_link_libraries(crane3d_eval PRIVATE crane3d::crane3d crane3d_warnings)
