cmake_minimum_required(VERSION 3.25)
project(vigil VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Patrol-robot firmware: panoramic teach-and-repeat with anomaly detection")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(VIGIL_WITH_FFTW "Use FFTW3 (GPL-2-or-later) for the row FFTs instead of the permissive default" OFF)
option(VIGIL_BUILD_TESTS "Build the unit tests" ON)
option(VIGIL_BUILD_BENCH "Build the benchmarks" ON)
option(VIGIL_WERROR "Treat warnings on Vigil's own code as errors" ON)
set(VIGIL_SANITIZERS "" CACHE STRING "Comma-separated -fsanitize= list for the dev build (e.g. address,undefined)")

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(VigilWarnings)

if(VIGIL_SANITIZERS)
  add_compile_options(-fsanitize=${VIGIL_SANITIZERS} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${VIGIL_SANITIZERS})
else()
  # Debian's hardening flags (dpkg-buildflags): the checked memcpy, snprintf &
  # co. where a size is known at compile time. Only with optimisation (the
  # checks need it) and never with a sanitizer (which replaces those calls).
  add_compile_options("$<$<CONFIG:Release>:-U_FORTIFY_SOURCE;-D_FORTIFY_SOURCE=2>")
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs video videoio)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

# Layers: each folder is one target; the links below are the only allowed
# dependency directions (docs/architecture.md):
#   app -> dsp, drivers, rtos_shim;  drivers -> rtos_shim, dsp (data types);
#   dsp -> third-party maths only;   rtos_shim -> POSIX only.
add_subdirectory(rtos_shim)
add_subdirectory(dsp)
add_subdirectory(drivers)
add_subdirectory(app)
# The .deb for the robot (make package): install rules and CPack.
include(VigilPackaging)

if(VIGIL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
