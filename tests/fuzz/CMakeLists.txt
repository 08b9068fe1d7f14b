# SPDX-License-Identifier: Apache-2.0
# libFuzzer targets (make fuzz; docs/robustness.md): the configuration parser and the LUT reader.
# Configured on its own with clang and the library built with -fsanitize=fuzzer-no-link,address,
# undefined (the Makefile passes those flags); the tests are not built then.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SPARKLE_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
foreach(target fuzz_config fuzz_lut)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE sparkle_baker)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
