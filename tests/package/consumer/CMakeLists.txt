# SPDX-License-Identifier: Apache-2.0
# A project outside sparkle that uses it as an engine would: by find_package (an installed tree,
# CMAKE_PREFIX_PATH) or by add_subdirectory (SPARKLE_SOURCE_DIR). tests/package/check_package.sh
# builds it both ways.
cmake_minimum_required(VERSION 3.20)
project(sparkle_consumer LANGUAGES CXX)
if(SPARKLE_SOURCE_DIR)
  add_subdirectory(${SPARKLE_SOURCE_DIR} sparkle EXCLUDE_FROM_ALL)
else()
  find_package(sparkle 0.1 CONFIG REQUIRED)
endif()
# The reader and the reference consumer alone: no OpenCL, no FFTW.
add_executable(read_lut read_lut.cpp)
target_link_libraries(read_lut PRIVATE sparkle::format)
# The baker's setup (the paint's laws and the sum's shape table), statically linked.
add_executable(prepare prepare.cpp)
target_link_libraries(prepare PRIVATE sparkle::baker_static)
# The scene renderer (sparkle::render over sparkle::format): no OpenCL, no FFTW either.
add_executable(render_panel render_panel.cpp)
target_link_libraries(render_panel PRIVATE sparkle::render)
