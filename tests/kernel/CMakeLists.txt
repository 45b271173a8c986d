# Kernel tests: the drivers against real kernel interfaces (SocketCAN/vcan,
# the GPIO character device with gpio-sim, uinput/evdev). This machine's
# kernel lacks those, so the binaries run inside a qemu guest booted from
# Debian's kernel (the harness here; ../shared/docs/kernel-test-vm.md); on a
# host without the interface each test skips and says why.
#
# Convention: tests/kernel/test_kernel_<area>.cpp, GoogleTest, links
# vigil_drivers_hw only (no OpenCV), so that the guest needs few libraries.
file(GLOB VIGIL_KERNEL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_kernel_*.cpp)
set(VIGIL_KERNEL_TEST_TARGETS "")
foreach(test_source IN LISTS VIGIL_KERNEL_TESTS)
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_link_libraries(${test_name} PRIVATE vigil_drivers_hw vigil_test_support GTest::gtest GTest::gtest_main)
  vigil_target_warnings(${test_name})
  list(APPEND VIGIL_KERNEL_TEST_TARGETS ${test_name})
endforeach()
