# Cross toolchain for arm64 onboard computers (Raspberry Pi 4/5, Jetson).
# The sysroot (arm64 Debian packages unpacked into a folder) is set with
# VIGIL_SYSROOT; its recipe arrives with the deployment work.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
if(DEFINED ENV{VIGIL_SYSROOT})
  set(CMAKE_SYSROOT "$ENV{VIGIL_SYSROOT}")
  set(CMAKE_FIND_ROOT_PATH "$ENV{VIGIL_SYSROOT}")
endif()
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
