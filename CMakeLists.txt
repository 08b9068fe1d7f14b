cmake_minimum_required(VERSION 3.20)
project(sparkle VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(OpenCL REQUIRED)
find_package(OpenEXR 3 CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(tomlplusplus 3 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
find_package(Threads REQUIRED)

# Kernel sources compiled into the binary (the --kernel-dir option reads them from a folder).
set(KERNEL_FILES ${CMAKE_SOURCE_DIR}/kernels/prelude.cl ${CMAKE_SOURCE_DIR}/kernels/sparkle_model.h
                 ${CMAKE_SOURCE_DIR}/kernels/bake.cl ${CMAKE_SOURCE_DIR}/kernels/flake_sim.h
                 ${CMAKE_SOURCE_DIR}/kernels/flake_sim.cl ${CMAKE_SOURCE_DIR}/kernels/sum_reference.h
                 ${CMAKE_SOURCE_DIR}/kernels/sum_methods.cl)
set(EMBEDDED_KERNELS ${CMAKE_BINARY_DIR}/generated/embedded_kernels.cpp)
add_custom_command(
  OUTPUT ${EMBEDDED_KERNELS}
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${CMAKE_SOURCE_DIR}/kernels -DOUTPUT=${EMBEDDED_KERNELS}
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${KERNEL_FILES} ${CMAKE_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernel sources")

add_library(sparkle_lib STATIC
  host/src/config.cpp
  host/src/paint_laws.cpp
  host/src/shape_table.cpp
  host/src/bake_setup.cpp
  host/src/opencl_runtime.cpp
  host/src/baker.cpp
  host/src/lut_io.cpp
  host/src/consumer.cpp
  host/src/flake_simulator.cpp
  host/src/sum_methods.cpp
  host/src/visible_fraction.cpp
  host/src/visible_fraction_store.cpp
  host/src/statistics.cpp
  host/src/multi_bounce.cpp
  ${EMBEDDED_KERNELS})
target_include_directories(sparkle_lib PUBLIC host/include kernels)
target_compile_definitions(sparkle_lib PUBLIC CL_HPP_ENABLE_EXCEPTIONS CL_HPP_TARGET_OPENCL_VERSION=120
                                              CL_HPP_MINIMUM_OPENCL_VERSION=120)
target_link_libraries(sparkle_lib PUBLIC OpenCL::OpenCL OpenEXR::OpenEXR CLI11::CLI11
                                         PkgConfig::FFTW3 Threads::Threads
                                  PRIVATE tomlplusplus::tomlplusplus)
target_compile_options(sparkle_lib PRIVATE -Wall -Wextra -Wno-ignored-attributes)

add_executable(sparkle host/cli/main.cpp host/cli/json_report.cpp)
target_link_libraries(sparkle PRIVATE sparkle_lib nlohmann_json::nlohmann_json)
target_compile_options(sparkle PRIVATE -Wall -Wextra -Wno-ignored-attributes)

option(SPARKLE_TESTS "Build the tests" ON)
if(SPARKLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
option(SPARKLE_BENCHMARKS "Build the benchmarks" ON)
if(SPARKLE_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
