# The fuzz target: a libFuzzer binary with Clang, otherwise the same source with its own
# seeded random driver (main() behind CRANE3D_FUZZ_DRIVER). Sanitized either way.
add_executable(crane3d_fuzz crane3d_fuzz.cpp)
target_link_libraries(crane3d_fuzz PRIVATE crane3d::cvodes crane3d_warnings)
set(_fuzz_san -fsanitize=address,undefined,float-cast-overflow
  -fno-sanitize-recover=undefined,float-cast-overflow -fno-omit-frame-pointer)
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(crane3d_fuzz PRIVATE -fsanitize=fuzzer ${_fuzz_san})
  target_link_options(crane3d_fuzz PRIVATE -fsanitize=fuzzer ${_fuzz_san})
  add_test(NAME crane3d_fuzz_smoke COMMAND crane3d_fuzz -runs=20000 -seed=1)
else()
  target_compile_definitions(crane3d_fuzz PRIVATE CRANE3D_FUZZ_DRIVER)
  target_compile_options(crane3d_fuzz PRIVATE ${_fuzz_san})
  target_link_options(crane3d_fuzz PRIVATE ${_fuzz_san})
  add_test(NAME crane3d_fuzz_smoke COMMAND crane3d_fuzz 20000 20)
endif()
