find_package(GTest REQUIRED)
include(GoogleTest)

# Tests may use the real images beside the project when they are there and
# skip cleanly when not; the product never needs them.
set(VIGIL_SHARED_DATA_DEFAULT "${PROJECT_SOURCE_DIR}/../shared/data")

add_library(vigil_test_support INTERFACE)
target_include_directories(vigil_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(vigil_test_support INTERFACE
  VIGIL_SHARED_DATA_DEFAULT="${VIGIL_SHARED_DATA_DEFAULT}"
  VIGIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VIGIL_TEST_SCRATCH="${CMAKE_CURRENT_BINARY_DIR}/scratch"
  VIGIL_BINARY="$<TARGET_FILE:vigil>")

# One executable per area: tests/unit/test_<area>.cpp.
file(GLOB VIGIL_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
foreach(test_source IN LISTS VIGIL_UNIT_TESTS)
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_link_libraries(${test_name} PRIVATE vigil_app vigil_test_support GTest::gtest GTest::gtest_main)
  vigil_target_warnings(${test_name})
  add_dependencies(${test_name} vigil)
  gtest_discover_tests(${test_name} DISCOVERY_MODE PRE_TEST
                       PROPERTIES LABELS unit ENVIRONMENT "VIGIL_TEST_TMP=${CMAKE_CURRENT_BINARY_DIR}/tmp")
endforeach()

if(VIGIL_BUILD_BENCH)
  add_subdirectory(bench)
endif()
