find_package(GTest REQUIRED)
include(GoogleTest)

# Tests run on PoCL's CPU OpenCL only, with a kernel cache inside the build tree: test_support.cpp
# sets POCL_CACHE_DIR and OCL_ICD_VENDORS (unless already set) before any OpenCL call, and knows
# the CLI binary and the source tree from these definitions.
set(POCL_CACHE ${CMAKE_BINARY_DIR}/pocl-cache)
file(MAKE_DIRECTORY ${POCL_CACHE})
add_library(sparkle_test_support STATIC test_support.cpp)
target_link_libraries(sparkle_test_support PUBLIC sparkle_lib GTest::gtest)
target_include_directories(sparkle_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(sparkle_test_support PRIVATE
  SPARKLE_TEST_CLI="$<TARGET_FILE:sparkle>" SPARKLE_TEST_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  SPARKLE_TEST_POCL_CACHE="${POCL_CACHE}")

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
sparkle_test(test_cli)
sparkle_test(test_multidevice)

# The same bake under several PoCL device sets must give bit-identical LUTs (one process each).
set(POCL_SETS "pthread" "pthread pthread" "basic basic basic" "pthread basic")
set(index 0)
foreach(set IN LISTS POCL_SETS)
  add_test(NAME multidevice_bake_${index}
           COMMAND ${CMAKE_COMMAND} -E env "POCL_DEVICES=${set}" POCL_MAX_PTHREAD_COUNT=1
                   $<TARGET_FILE:test_multidevice> --gtest_filter=MultiDevice.WritesReferenceForThisDeviceSet
                   --gtest_also_run_disabled_tests)
  set_tests_properties(multidevice_bake_${index} PROPERTIES ENVIRONMENT "${TEST_ENV};SPARKLE_MULTIDEVICE_OUT=${CMAKE_BINARY_DIR}/multidevice/set${index}.exr"
                       FIXTURES_SETUP multidevice)
  math(EXPR index "${index} + 1")
endforeach()
