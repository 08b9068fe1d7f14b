find_package(GTest REQUIRED)
include(GoogleTest)

# Tests run on PoCL's CPU OpenCL only, with a kernel cache inside the build tree.
set(POCL_CACHE ${CMAKE_BINARY_DIR}/pocl-cache)
file(MAKE_DIRECTORY ${POCL_CACHE})
set(TEST_ENV "POCL_CACHE_DIR=${POCL_CACHE}" "OCL_ICD_VENDORS=/etc/OpenCL/vendors/pocl.icd"
             "SPARKLE_CLI=$<TARGET_FILE:sparkle>" "SPARKLE_SOURCE_DIR=${CMAKE_SOURCE_DIR}")

function(sparkle_test name)
  add_executable(${name} ${name}.cpp test_support.cpp)
  target_link_libraries(${name} PRIVATE sparkle_lib GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_dependencies(${name} sparkle)
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "${TEST_ENV}" ${ARGN})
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
