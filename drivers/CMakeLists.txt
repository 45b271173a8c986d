# drivers: one interface per device kind and its backends. May use rtos_shim
# (clock, queues) and dsp's plain data types; holds no mission logic.
file(GLOB VIGIL_DRIVERS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/sim/*.cpp)
add_library(vigil_drivers STATIC ${VIGIL_DRIVERS_SOURCES})
add_library(vigil::drivers ALIAS vigil_drivers)
target_include_directories(vigil_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vigil_drivers PUBLIC vigil_rtos_shim vigil_dsp opencv_imgcodecs
                      PRIVATE tomlplusplus::tomlplusplus)
vigil_target_warnings(vigil_drivers)
