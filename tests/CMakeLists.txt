# SPDX-License-Identifier: Apache-2.0
# make fuzz: only the libFuzzer targets of tests/fuzz, in their own clang build (off by default).
option(SPARKLE_FUZZ "Build only the libFuzzer targets (tests/fuzz; needs clang)" OFF)
if(SPARKLE_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

find_package(GTest REQUIRED)
include(GoogleTest)

# Tests run on PoCL's CPU OpenCL only, with a kernel cache inside the build tree: test_support.cpp
# sets POCL_CACHE_DIR, SPARKLE_CACHE_DIR (build/sparkle-cache) and OCL_ICD_VENDORS (unless already
# set) before any OpenCL call, and knows
# the CLI binary and the source tree from these definitions.
set(POCL_CACHE ${PROJECT_BINARY_DIR}/pocl-cache)
file(MAKE_DIRECTORY ${POCL_CACHE})
add_library(sparkle_test_support STATIC test_support.cpp)
target_link_libraries(sparkle_test_support PUBLIC sparkle_baker GTest::gtest)
target_include_directories(sparkle_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(sparkle_test_support PRIVATE
  SPARKLE_TEST_CLI="$<TARGET_FILE:sparkle>" SPARKLE_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SPARKLE_TEST_POCL_CACHE="${POCL_CACHE}" SPARKLE_TEST_SPARKLE_CACHE="${PROJECT_BINARY_DIR}/sparkle-cache")

function(sparkle_test name)
  add_executable(${name} ${name}.cpp)
  # The whole archive: its static initialiser sets the OpenCL environment.
  target_link_libraries(${name} PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,sparkle_test_support>" GTest::gtest_main)
  add_dependencies(${name} sparkle)
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60 ${ARGN})
endfunction()

sparkle_test(test_model)
sparkle_test(test_sparkle_probability)
sparkle_test(test_shape_table)
sparkle_test(test_kernels)
sparkle_test(test_distribution)
sparkle_test(test_lut_io)
sparkle_test(test_export)
target_link_libraries(test_export PRIVATE nlohmann_json::nlohmann_json)  # reads the export's JSON
sparkle_test(test_cli)
target_link_libraries(test_cli PRIVATE nlohmann_json::nlohmann_json)  # reads the --json output
sparkle_test(test_ground_truth)
sparkle_test(test_occluders)
sparkle_test(test_glsl)
sparkle_test(test_hlsl)
sparkle_test(test_edge_stability)
sparkle_test(test_sum_methods)
sparkle_test(test_baker)
sparkle_test(test_multi_bounce)
sparkle_test(test_ranges)
sparkle_test(test_visible_fraction)
sparkle_test(test_caches)
sparkle_test(test_lookup_check)
sparkle_test(test_resolution_search)
sparkle_test(test_scene)
sparkle_test(test_render)
target_link_libraries(test_render PRIVATE sparkle_render)
# Under `make test-sanitize` (docs/robustness.md): ASan's slow unwinder deadlocks in libgcc's FDE
# lock when llvmpipe's JIT registers its EH frames (a malloc inside _Unwind_Find_FDE unwinds
# again), and Mesa's memory at exit (from modules unloaded by eglTerminate) cannot be told from a
# leak: this test unwinds fast and without LeakSanitizer; ASan and UBSan still check it.
sparkle_test(test_glsl_render PROPERTIES ENVIRONMENT_MODIFICATION
             "ASAN_OPTIONS=string_append::fast_unwind_on_malloc=1:detect_leaks=0")
target_link_libraries(test_glsl_render PRIVATE sparkle_render)
target_link_libraries(test_lookup_check PRIVATE nlohmann_json::nlohmann_json)  # reads check --json

# The same bake under several PoCL device sets must give bit-identical LUTs: one process per set
# writes its LUT (and checks work sharing and injected faults), then one compares them all.
add_executable(test_multidevice test_multidevice.cpp)
target_link_libraries(test_multidevice PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,sparkle_test_support>" GTest::gtest_main)
set(MULTIDEVICE_DIR ${PROJECT_BINARY_DIR}/multidevice)
set(POCL_SETS "pthread" "pthread pthread" "basic basic basic" "pthread basic")
list(LENGTH POCL_SETS set_count)
set(index 0)
foreach(set IN LISTS POCL_SETS)
  add_test(NAME multidevice_set${index}
           COMMAND ${CMAKE_COMMAND} -E env "POCL_DEVICES=${set}" POCL_MAX_PTHREAD_COUNT=1
                   SPARKLE_MULTIDEVICE_OUT=${MULTIDEVICE_DIR}/set${index}.exr
                   $<TARGET_FILE:test_multidevice> --gtest_filter=MultiDeviceSet.*)
  set_tests_properties(multidevice_set${index} PROPERTIES FIXTURES_SETUP multidevice)
  math(EXPR index "${index} + 1")
endforeach()
add_test(NAME multidevice_identical
         COMMAND ${CMAKE_COMMAND} -E env SPARKLE_MULTIDEVICE_DIR=${MULTIDEVICE_DIR}
                 SPARKLE_MULTIDEVICE_SETS=${set_count}
                 $<TARGET_FILE:test_multidevice> --gtest_filter=MultiDeviceCompare.*)
set_tests_properties(multidevice_identical PROPERTIES FIXTURES_REQUIRED multidevice)

# The package (issue 10): installed into a fresh prefix and used by an outside project through
# find_package and through add_subdirectory (tests/package/check_package.sh).
add_test(NAME package_install_and_consume
         COMMAND bash ${PROJECT_SOURCE_DIR}/tests/package/check_package.sh ${PROJECT_SOURCE_DIR}
                 ${PROJECT_BINARY_DIR} ${PROJECT_BINARY_DIR}/package-test)
set_tests_properties(package_install_and_consume PROPERTIES TIMEOUT 900
  ENVIRONMENT "OCL_ICD_VENDORS=/etc/OpenCL/vendors/pocl.icd;POCL_CACHE_DIR=${POCL_CACHE};SPARKLE_CACHE_DIR=${PROJECT_BINARY_DIR}/sparkle-cache")
sparkle_test(test_flake_truth)
target_link_libraries(test_flake_truth PRIVATE sparkle_truth)
