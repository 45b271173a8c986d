# Kernel tests: the drivers against real kernel interfaces (SocketCAN/vcan,
# the GPIO character device with gpio-sim, uinput/evdev). This machine's
# kernel lacks those, so the binaries run inside a qemu guest booted from
# Debian's kernel (run-in-vm here; docs/kernel-tests.md,
# ../shared/docs/kernel-test-vm.md); on a host without the interface each
# test skips and says why.
#
# Convention: tests/kernel/test_kernel_<area>.cpp, GoogleTest, links
# vigil_drivers_hw only (no OpenCV), so that the guest needs few libraries.
# kernel_vm.hpp has the skip-or-fail rule and the gpio-sim helper.
#
# ctest: in a build without sanitizers, kernel_vm.<binary> boots the guest
# and runs the binary there (label kernel; SKIPPED with the reason where the
# VM cannot run: no qemu, no packages, not x86_64). In a sanitizer build (dev)
# the binaries run on the host, where every test skips.
set(vigil_kernel_native OFF)
if(NOT VIGIL_SANITIZERS AND NOT CMAKE_CROSSCOMPILING AND CMAKE_HOST_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set(vigil_kernel_native ON)
endif()
option(VIGIL_KERNEL_TESTS_STATIC "Link tests/kernel/test_kernel_* statically (the guest has no libraries)"
       ${vigil_kernel_native})
option(VIGIL_KERNEL_VM_TESTS "Register the kernel tests as ctest tests run inside the qemu guest"
       ${vigil_kernel_native})
# pkg-config's imported targets (pkg_check_modules(... IMPORTED_TARGET)) name
# a library by its path, e.g. /usr/lib/x86_64-linux-gnu/libgpiod.so, and a
# -static link refuses a shared object. Linking such a library by name lets
# -static take libgpiod.a (and the shared library everywhere else):
#   pkg_check_modules(VIGIL_LIBGPIOD REQUIRED libgpiod)
#   target_link_libraries(vigil_drivers_hw PUBLIC ${VIGIL_LIBGPIOD_LIBRARIES})
#   target_link_directories(vigil_drivers_hw PUBLIC ${VIGIL_LIBGPIOD_LIBRARY_DIRS})
#   target_include_directories(vigil_drivers_hw PUBLIC ${VIGIL_LIBGPIOD_INCLUDE_DIRS})
# Until then the kernel tests link dynamically and run-in-vm copies their
# libraries (ldd) into the guest, which works as well, a little slower.
set(vigil_kernel_static ${VIGIL_KERNEL_TESTS_STATIC})
if(vigil_kernel_static)
  # FindPkgConfig keeps each call's arguments in the cache.
  get_cmake_property(vigil_cache_vars CACHE_VARIABLES)
  foreach(var IN LISTS vigil_cache_vars)
    if(var MATCHES "^__pkg_config_arguments_(.+)$")
      set(prefix ${CMAKE_MATCH_1})
      if("IMPORTED_TARGET" IN_LIST ${var} AND ${prefix}_LIBRARIES)
        message(STATUS "kernel tests: linked dynamically: pkg-config's target for ${${prefix}_MODULE_NAME} "
                       "names the shared library (tests/kernel/CMakeLists.txt says how to make them static)")
        set(vigil_kernel_static OFF)
      endif()
    endif()
  endforeach()
endif()
set(VIGIL_KERNEL_VM_TIMEOUT 150 CACHE STRING "Seconds one guest boot may take (qemu runs under timeout)")

set(VIGIL_KERNEL_RUN_IN_VM ${CMAKE_CURRENT_SOURCE_DIR}/run-in-vm)
file(GLOB VIGIL_KERNEL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_kernel_*.cpp)
set(VIGIL_KERNEL_TEST_TARGETS "")
# One target to build them all: cmake --build --preset release --target vigil_kernel_tests
add_custom_target(vigil_kernel_tests)
foreach(test_source IN LISTS VIGIL_KERNEL_TESTS)
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_link_libraries(${test_name} PRIVATE vigil_drivers_hw vigil_test_support GTest::gtest GTest::gtest_main)
  if(vigil_kernel_static)
    # libgtest.a, libstdc++.a, libc.a (and libgpiod.a) exist on Debian: one
    # file to copy into the initramfs, nothing to resolve there.
    target_link_options(${test_name} PRIVATE -static)
  endif()
  vigil_target_warnings(${test_name})
  add_dependencies(vigil_kernel_tests ${test_name})
  list(APPEND VIGIL_KERNEL_TEST_TARGETS ${test_name})

  if(VIGIL_KERNEL_VM_TESTS)
    add_test(NAME kernel_vm.${test_name}
             COMMAND ${VIGIL_KERNEL_RUN_IN_VM} --timeout ${VIGIL_KERNEL_VM_TIMEOUT} $<TARGET_FILE:${test_name}>)
    math(EXPR vigil_kernel_ctest_timeout "${VIGIL_KERNEL_VM_TIMEOUT} + 300")  # + a first run: downloads, module build (~1-2 min)
    set_tests_properties(kernel_vm.${test_name} PROPERTIES
      LABELS kernel SKIP_RETURN_CODE 77 TIMEOUT ${vigil_kernel_ctest_timeout})
  else()
    gtest_discover_tests(${test_name} DISCOVERY_MODE PRE_TEST TEST_PREFIX kernel_host.
                         PROPERTIES LABELS kernel)
  endif()
endforeach()
