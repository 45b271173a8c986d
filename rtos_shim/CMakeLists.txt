# rtos_shim: the only layer that touches threads and clocks. POSIX only.
file(GLOB VIGIL_RTOS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vigil_rtos_shim STATIC ${VIGIL_RTOS_SOURCES})
add_library(vigil::rtos_shim ALIAS vigil_rtos_shim)
target_include_directories(vigil_rtos_shim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vigil_rtos_shim PUBLIC Threads::Threads)
vigil_target_warnings(vigil_rtos_shim)
