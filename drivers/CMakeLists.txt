# drivers: one interface per device kind and its backends. May use rtos_shim
# (clock, queues) and dsp's plain data types; holds no mission logic.
#
# Two libraries, so that the kernel tests (tests/kernel/, run inside a qemu
# guest) and the parser fuzzers (tests/fuzz/) link small static binaries
# without OpenCV:
#   vigil_drivers_hw: the interfaces' shared code and every driver that talks
#     to a kernel interface (serial/pty, SocketCAN, GPIO character device,
#     evdev) with the simulators of their far ends: drivers/src/hw/*.cpp.
#     Links rtos_shim and uses dsp's header-only types (Expected) only.
#   vigil_drivers: everything else (cameras, the simulated world's devices).
add_library(vigil_drivers_hw STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/src/base.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/gpio.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/joystick.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/lifecycle.cpp)
file(GLOB VIGIL_DRIVERS_HW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/hw/*.cpp)
target_sources(vigil_drivers_hw PRIVATE ${VIGIL_DRIVERS_HW_SOURCES})
add_library(vigil::drivers_hw ALIAS vigil_drivers_hw)
target_include_directories(vigil_drivers_hw PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                                   ${PROJECT_SOURCE_DIR}/dsp/include)
target_link_libraries(vigil_drivers_hw PUBLIC vigil_rtos_shim)
vigil_target_warnings(vigil_drivers_hw)

file(GLOB VIGIL_DRIVERS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/sim/*.cpp)
list(REMOVE_ITEM VIGIL_DRIVERS_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/src/base.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/gpio.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/joystick.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/lifecycle.cpp)
add_library(vigil_drivers STATIC ${VIGIL_DRIVERS_SOURCES})
add_library(vigil::drivers ALIAS vigil_drivers)
target_include_directories(vigil_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vigil_drivers PUBLIC vigil_drivers_hw vigil_rtos_shim vigil_dsp opencv_imgcodecs
                      PRIVATE tomlplusplus::tomlplusplus)
vigil_target_warnings(vigil_drivers)
