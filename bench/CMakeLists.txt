find_package(benchmark REQUIRED)
add_executable(crane3d_bench_model bench_model.cpp)
target_link_libraries(crane3d_bench_model PRIVATE crane3d::crane3d crane3d_warnings benchmark::benchmark)
