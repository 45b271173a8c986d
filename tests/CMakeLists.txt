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

# One executable per area: tests/unit/test_<area>.cpp; one ctest test per
# executable (VIGIL_TEST_PER_BINARY, the default), or per GoogleTest case
# with it OFF. Processes cost: under qemu-user the cross build's dsp and
# rtos cases took 822 s of test time as 331 processes, 369 s as 19
# (docs/cross-build.md); a loaded CI machine (stop 13) took 2 s to start and
# end the smallest test executable and 12-17 s for an AddressSanitizer one
# linked with the app, against 0.00 / 0.4 s here, for each of 651 cases.
option(VIGIL_TEST_PER_BINARY "One ctest test per test executable instead of per GoogleTest case" ON)
file(GLOB VIGIL_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
# The tests the ThreadSanitizer build runs (labels rtos, rtos_timing, threads): one
# target to build them all, `cmake --build --preset tsan --target vigil_thread_tests`.
add_custom_target(vigil_thread_tests)
# The pure-computation tests that the cross build runs under qemu-user
# (labels dsp and rtos, docs/cross-build.md): one target to build them all,
# `cmake --build --preset cross-aarch64 --target vigil_cross_tests`.
add_custom_target(vigil_cross_tests)
# Labels (one per test: gtest_discover_tests flattens a list of them):
#   dsp          includes nothing of Vigil but dsp headers and the support
#                headers below; links vigil_dsp (and opencv_imgcodecs)
#   rtos         the real-time primitives' queues and buffers (no timing)
#   rtos_timing  the real-time tasks: clocks, priorities, periods
#   threads      the firmware's tasks on threads
#   unit         everything else (app, drivers, simulation, command line)
# The ThreadSanitizer build runs rtos, rtos_timing and threads.
set(VIGIL_DSP_TEST_INCLUDES "vigil/dsp/[^\"]+|allocation_counter.hpp|anomaly_scenes.hpp|synthetic_mirror.hpp|test_data.hpp")
foreach(test_source IN LISTS VIGIL_UNIT_TESTS)
  get_filename_component(test_name ${test_source} NAME_WE)
  if(test_name MATCHES "^test_(rtos|threaded)_")
    add_dependencies(vigil_thread_tests ${test_name})
  endif()
  add_executable(${test_name} ${test_source})
  set(test_label unit)
  set(test_is_dsp OFF)
  if(NOT test_name MATCHES "^test_(rtos|threaded)_")
    file(STRINGS ${test_source} test_includes REGEX "^#include \"")
    # A new include may move the test out of dsp: configure again then.
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${test_source})
    set(test_is_dsp ON)
    foreach(include_line IN LISTS test_includes)
      if(NOT include_line MATCHES "^#include \"(${VIGIL_DSP_TEST_INCLUDES})\"")
        set(test_is_dsp OFF)
      endif()
    endforeach()
  endif()
  if(test_name MATCHES "^test_rtos_")
    # The real-time primitives know nothing of the robot: their tests link
    # rtos_shim alone, so the ThreadSanitizer build (preset tsan) need not
    # build OpenCV-linked code or the vigil binary to run them.
    target_link_libraries(${test_name} PRIVATE vigil_rtos_shim vigil_test_support GTest::gtest GTest::gtest_main)
    if(test_name STREQUAL "test_rtos_queues")
      set(test_label rtos)
      add_dependencies(vigil_cross_tests ${test_name})
    else()
      set(test_label rtos_timing)
    endif()
  elseif(test_is_dsp)
    # opencv_imgcodecs: the support headers read the test images.
    target_link_libraries(${test_name} PRIVATE vigil_dsp opencv_imgcodecs vigil_test_support GTest::gtest
                                               GTest::gtest_main)
    set(test_label dsp)
    add_dependencies(vigil_cross_tests ${test_name})
  else()
    target_link_libraries(${test_name} PRIVATE vigil_app vigil_test_support GTest::gtest GTest::gtest_main)
    add_dependencies(${test_name} vigil)
    # The firmware's tasks on threads: also run under ThreadSanitizer.
    if(test_name MATCHES "^test_threaded_")
      set(test_label threads)
    endif()
  endif()
  vigil_target_warnings(${test_name})
  if(VIGIL_TEST_PER_BINARY)
    add_test(NAME ${test_name} COMMAND ${test_name})
    # Every case of the executable in one test: ctest's default 1500 s is
    # one case's share, not an area's under a sanitizer on a slow machine.
    set_tests_properties(${test_name} PROPERTIES LABELS ${test_label} TIMEOUT 3600
                         ENVIRONMENT "VIGIL_TEST_TMP=${CMAKE_CURRENT_BINARY_DIR}/tmp")
  else()
    gtest_discover_tests(${test_name} DISCOVERY_MODE PRE_TEST
                         PROPERTIES LABELS ${test_label} ENVIRONMENT "VIGIL_TEST_TMP=${CMAKE_CURRENT_BINARY_DIR}/tmp")
  endif()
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
