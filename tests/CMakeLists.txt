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
# The tests the ThreadSanitizer build runs (labels rtos and threads): one
# target to build them all, `cmake --build --preset tsan --target vigil_thread_tests`.
add_custom_target(vigil_thread_tests)
foreach(test_source IN LISTS VIGIL_UNIT_TESTS)
  get_filename_component(test_name ${test_source} NAME_WE)
  if(test_name MATCHES "^test_(rtos|threaded)_")
    add_dependencies(vigil_thread_tests ${test_name})
  endif()
  add_executable(${test_name} ${test_source})
  set(test_label unit)
  if(test_name MATCHES "^test_rtos_")
    # The real-time primitives know nothing of the robot: their tests link
    # rtos_shim alone, so the ThreadSanitizer build (preset tsan) need not
    # build OpenCV-linked code or the vigil binary to run them.
    target_link_libraries(${test_name} PRIVATE vigil_rtos_shim vigil_test_support GTest::gtest GTest::gtest_main)
    set(test_label rtos)  # one label: gtest_discover_tests flattens a list of them
  else()
    target_link_libraries(${test_name} PRIVATE vigil_app vigil_test_support GTest::gtest GTest::gtest_main)
    add_dependencies(${test_name} vigil)
    # The firmware's tasks on threads: also run under ThreadSanitizer.
    if(test_name MATCHES "^test_threaded_")
      set(test_label threads)
    endif()
  endif()
  vigil_target_warnings(${test_name})
  gtest_discover_tests(${test_name} DISCOVERY_MODE PRE_TEST
                       PROPERTIES LABELS ${test_label} ENVIRONMENT "VIGIL_TEST_TMP=${CMAKE_CURRENT_BINARY_DIR}/tmp")
endforeach()

add_subdirectory(kernel)
add_subdirectory(package)
# The fuzzers need clang's libFuzzer: only in a clang build that asks for them.
option(VIGIL_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (clang)" OFF)
if(VIGIL_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

if(VIGIL_BUILD_BENCH)
  add_subdirectory(bench)
endif()
