# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.20)
project(sparkle VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)  # compile_commands.json for scripts/lint.sh tidy
if(NOT CMAKE_BUILD_TYPE AND CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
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
find_package(PNG REQUIRED)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(CheckLinkerFlag)

# A build ID in every binary: the caches of values that depend on the code (the shape and light
# tables, host/baker/src/bake_setup.cpp) key by it, so that another build computes them again.
check_linker_flag(CXX "-Wl,--build-id=sha1" SPARKLE_LINKER_BUILD_ID)
if(SPARKLE_LINKER_BUILD_ID)
  add_link_options("-Wl,--build-id=sha1")
endif()

# The one version number: project(VERSION) above, configured into sparkle/version.hpp (the CLI's
# --version, the LUT header's sparkleSoftware, the package's version file).
set(SPARKLE_GENERATED_INCLUDE ${PROJECT_BINARY_DIR}/generated/include)
configure_file(host/format/include/sparkle/version.hpp.in ${SPARKLE_GENERATED_INCLUDE}/sparkle/version.hpp @ONLY)

# Kernel sources compiled into the binary (the --kernel-dir option reads them from a folder).
set(KERNEL_HEADERS ${PROJECT_SOURCE_DIR}/kernels/sparkle_model.h ${PROJECT_SOURCE_DIR}/kernels/flake_sim.h
                   ${PROJECT_SOURCE_DIR}/kernels/sum_reference.h)
set(KERNEL_FILES ${PROJECT_SOURCE_DIR}/kernels/prelude.cl ${PROJECT_SOURCE_DIR}/kernels/bake.cl
                 ${PROJECT_SOURCE_DIR}/kernels/flake_sim.cl ${PROJECT_SOURCE_DIR}/kernels/sum_methods.cl
                 ${KERNEL_HEADERS})
set(EMBEDDED_KERNELS ${PROJECT_BINARY_DIR}/generated/embedded_kernels.cpp)
add_custom_command(
  OUTPUT ${EMBEDDED_KERNELS}
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${PROJECT_SOURCE_DIR}/kernels -DOUTPUT=${EMBEDDED_KERNELS}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${KERNEL_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernel sources")

# Two layers, each a static and a shared library from one set of objects (README, "Using the
# library"):
#   sparkle::format  the LUT file, its header, the configuration, the reference consumer and the
#                    engine-texture export (host/format; OpenEXR, and toml++ and nlohmann/json
#                    inside, header-only);
#   sparkle::baker   the model's host maths, the sum's shape table, the visible-fraction
#                    simulation, OpenCL devices and the bake (host/baker; OpenCL, FFTW, threads).
# The CLI (host/cli) is a thin layer over the baker.
function(sparkle_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;PUBLIC;PRIVATE;INCLUDE" ${ARGN})
  add_library(sparkle_${name}_objects OBJECT ${L_SOURCES})
  set_target_properties(sparkle_${name}_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_options(sparkle_${name}_objects PRIVATE -Wall -Wextra -Wno-ignored-attributes)
  foreach(kind IN ITEMS static shared)
    string(TOUPPER ${kind} type)
    set(target sparkle_${name})
    if(kind STREQUAL shared)
      set(target sparkle_${name}_shared)
    endif()
    add_library(${target} ${type} $<TARGET_OBJECTS:sparkle_${name}_objects>)
    set_target_properties(${target} PROPERTIES OUTPUT_NAME sparkle_${name} VERSION ${PROJECT_VERSION}
                                               SOVERSION ${PROJECT_VERSION_MAJOR})
    set(export_name ${name})
    if(kind STREQUAL static)
      set(export_name ${name}_static)
    endif()
    set_target_properties(${target} PROPERTIES EXPORT_NAME ${export_name})
  endforeach()
  foreach(target IN ITEMS sparkle_${name}_objects sparkle_${name} sparkle_${name}_shared)
    target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${L_INCLUDE}>
                                                $<BUILD_INTERFACE:${SPARKLE_GENERATED_INCLUDE}>
                                                $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/kernels>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/sparkle/kernels>)
    target_compile_features(${target} PUBLIC cxx_std_17)
  endforeach()
  target_link_libraries(sparkle_${name}_objects PUBLIC ${L_PUBLIC} PRIVATE ${L_PRIVATE})
  string(REPLACE "sparkle_format" "sparkle_format_shared" shared_public "${L_PUBLIC}")
  target_link_libraries(sparkle_${name} PUBLIC ${L_PUBLIC} PRIVATE ${L_PRIVATE})
  target_link_libraries(sparkle_${name}_shared PUBLIC ${shared_public} PRIVATE ${L_PRIVATE})
  add_library(sparkle::${name} ALIAS sparkle_${name}_shared)
  add_library(sparkle::${name}_static ALIAS sparkle_${name})
endfunction()

sparkle_layer(format
  SOURCES host/format/src/bulk_memory.cpp host/format/src/config.cpp host/format/src/lut_io.cpp host/format/src/consumer.cpp
          host/format/src/export.cpp host/format/src/image_io.cpp
  INCLUDE ${PROJECT_SOURCE_DIR}/host/format/include
  PUBLIC OpenEXR::OpenEXR
  PRIVATE tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json PNG::PNG)
# The scene renderer of `sparkle render` (the reference consumer, per pixel, on the CPU).
# glsl_shader.cpp: shaders/sparkle_lut.glsl run in a headless EGL OpenGL 4.5 context; the shader's
# text is compiled in (`sparkle render --backend glsl` works from any folder).
set(EMBEDDED_GLSL ${PROJECT_BINARY_DIR}/generated/embedded_glsl.cpp)
add_custom_command(
  OUTPUT ${EMBEDDED_GLSL}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${PROJECT_SOURCE_DIR}/shaders/sparkle_lut.glsl -DOUTPUT=${EMBEDDED_GLSL}
          -DNAME=kEmbeddedGlsl -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${PROJECT_SOURCE_DIR}/shaders/sparkle_lut.glsl ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  COMMENT "Embedding the GLSL recipe")
sparkle_layer(render
  SOURCES host/render/src/render.cpp host/render/src/glsl_shader.cpp ${EMBEDDED_GLSL}
  INCLUDE ${PROJECT_SOURCE_DIR}/host/render/include
  PUBLIC sparkle_format Threads::Threads
  PRIVATE tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json OpenGL::OpenGL OpenGL::EGL)

sparkle_layer(baker
  SOURCES
    host/baker/src/paint_laws.cpp
    host/baker/src/shape_table.cpp
    host/baker/src/bake_setup.cpp
    host/baker/src/opencl_runtime.cpp
    host/baker/src/baker.cpp
    host/baker/src/flake_simulator.cpp
    host/baker/src/sum_methods.cpp
    host/baker/src/visible_fraction.cpp
    host/baker/src/visible_fraction_store.cpp
    host/baker/src/cache_file.cpp
    host/baker/src/statistics.cpp
    host/baker/src/multi_bounce.cpp
    host/baker/src/lookup_check.cpp
    host/baker/src/resolution_search.cpp
    ${EMBEDDED_KERNELS}
  INCLUDE ${PROJECT_SOURCE_DIR}/host/baker/include
  PUBLIC sparkle_format OpenCL::OpenCL PkgConfig::FFTW3 Threads::Threads)
foreach(target IN ITEMS sparkle_baker_objects sparkle_baker sparkle_baker_shared)
  target_compile_definitions(${target} PUBLIC CL_HPP_ENABLE_EXCEPTIONS CL_HPP_TARGET_OPENCL_VERSION=120
                                              CL_HPP_MINIMUM_OPENCL_VERSION=120)
endforeach()

# The image-level ground truth (`sparkle render --backend flakes`): a scene from a fixed paint of
# explicit flakes (host/truth). Over the render and baker layers; internal to the CLI, the tests
# and the benchmarks, not installed.
add_library(sparkle_truth STATIC host/truth/src/flake_truth.cpp host/truth/src/path_stability.cpp)
target_include_directories(sparkle_truth PUBLIC ${PROJECT_SOURCE_DIR}/host/truth/include)
target_compile_options(sparkle_truth PRIVATE -Wall -Wextra -Wno-ignored-attributes)
target_link_libraries(sparkle_truth PUBLIC sparkle_render sparkle_baker)

add_executable(sparkle host/cli/main.cpp host/cli/json_report.cpp)
target_link_libraries(sparkle PRIVATE sparkle_baker sparkle_render sparkle_truth CLI11::CLI11
                                      nlohmann_json::nlohmann_json)
target_compile_options(sparkle PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# cmake --install: the libraries (static and shared), the headers (the kernels' shared maths
# under sparkle/kernels), the CLI, the shader includes, the docs, a CMake package (sparkle::format,
# sparkle::baker, and their _static variants) and pkg-config files.
install(TARGETS sparkle_format sparkle_format_shared sparkle_baker sparkle_baker_shared sparkle_render
                sparkle_render_shared
        EXPORT sparkleTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS sparkle RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY host/format/include/sparkle host/baker/include/sparkle host/render/include/sparkle
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.hpp")
install(FILES ${SPARKLE_GENERATED_INCLUDE}/sparkle/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sparkle)
install(FILES ${KERNEL_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sparkle/kernels)
install(DIRECTORY shaders/ DESTINATION ${CMAKE_INSTALL_DATADIR}/sparkle/shaders)
install(FILES README.md LICENSE DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR}/docs)
install(EXPORT sparkleTargets NAMESPACE sparkle:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sparkle)
configure_package_config_file(cmake/sparkleConfig.cmake.in ${PROJECT_BINARY_DIR}/sparkleConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sparkle)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/sparkleConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/sparkleConfig.cmake ${PROJECT_BINARY_DIR}/sparkleConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/sparkle)
foreach(pc IN ITEMS sparkle-format sparkle-baker sparkle-render)
  configure_file(cmake/${pc}.pc.in ${PROJECT_BINARY_DIR}/${pc}.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/${pc}.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endforeach()

# Tests and benchmarks by default only when this is the top-level project (not under
# add_subdirectory).
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(SPARKLE_TOP_LEVEL ON)
else()
  set(SPARKLE_TOP_LEVEL OFF)
endif()
option(SPARKLE_TESTS "Build the tests" ${SPARKLE_TOP_LEVEL})
if(SPARKLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
option(SPARKLE_BENCHMARKS "Build the benchmarks" ${SPARKLE_TOP_LEVEL})
if(SPARKLE_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
