# app: mission logic, configuration, the route store and the `vigil` command
# line. Wires the lower layers; does no image maths itself.
file(GLOB VIGIL_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/src/cli/*.cpp)
list(REMOVE_ITEM VIGIL_APP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
add_library(vigil_app STATIC ${VIGIL_APP_SOURCES})
add_library(vigil::app ALIAS vigil_app)
target_include_directories(vigil_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(ZLIB REQUIRED)  # crc32 for the route file's per-record checksums
target_link_libraries(vigil_app PUBLIC vigil_dsp vigil_drivers vigil_rtos_shim
                      tomlplusplus::tomlplusplus CLI11::CLI11 spdlog::spdlog
                      nlohmann_json::nlohmann_json opencv_imgcodecs ZLIB::ZLIB)
target_compile_definitions(vigil_app PUBLIC VIGIL_VERSION="${PROJECT_VERSION}"
                           PRIVATE VIGIL_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
vigil_target_warnings(vigil_app)

add_executable(vigil ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
target_link_libraries(vigil PRIVATE vigil_app)
vigil_target_warnings(vigil)
# Every symbol bound at start, the GOT then read-only: a real-time task's
# first call into a shared library does not run the lazy resolver (its lock,
# its page faults) in a cycle, and lintian's hardening-no-bindnow is met.
target_link_options(vigil PRIVATE LINKER:-z,relro LINKER:-z,now)
