# The Debian package (`make package`, docs/packaging.md): what goes where on
# the robot, and CPack's DEB generator configured for the build's target
# architecture (amd64 natively, arm64 from the cross-aarch64 preset).
#
#   /usr/bin/vigil                          the firmware and its tools
#   /etc/vigil/robot.toml                   the robot (conffile), made below
#   /etc/vigil/anomaly.toml, cameras/*.toml what robot.toml includes (conffiles)
#   /var/lib/vigil/                         routes and events (the service's user)
#   /usr/lib/systemd/system/vigil.service   Type=notify, watchdog, hardening
#   /usr/lib/udev/rules.d/70-vigil.rules    /dev/vigil-base, /dev/vigil-camera, gpio
#   postinst, prerm, postrm                 packaging/debian/
set(VIGIL_PACKAGING_DIR ${PROJECT_SOURCE_DIR}/packaging)
set(VIGIL_PACKAGING_BINARY_DIR ${PROJECT_BINARY_DIR}/packaging)
set(VIGIL_PACKAGE_MAINTAINER "Vigil maintainers <vigil@example.org>"
    CACHE STRING "Maintainer field of the .deb (name <address>)")

# ---- /etc/vigil/robot.toml ---------------------------------------------------
# The packaged robot file is config/robot-p3at.toml (the real robot's, kept
# up to date with the firmware and checked by test_robot_config) with the
# udev rules' stable device names and a header for the installed copy. Each
# replaced text must be found exactly once: a change to the example fails
# here instead of silently shipping /dev/ttyUSB0.
set(vigil_robot_example ${PROJECT_SOURCE_DIR}/config/robot-p3at.toml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${vigil_robot_example})
file(READ ${vigil_robot_example} vigil_robot_text)
function(vigil_replace_once from to)
  string(FIND "${vigil_robot_text}" "${from}" first)
  string(FIND "${vigil_robot_text}" "${from}" last REVERSE)
  if(first EQUAL -1 OR NOT first EQUAL last)
    message(FATAL_ERROR "packaging: '${from}' is not in config/robot-p3at.toml exactly once "
                        "(cmake/VigilPackaging.cmake makes /etc/vigil/robot.toml from it)")
  endif()
  string(REPLACE "${from}" "${to}" replaced "${vigil_robot_text}")
  set(vigil_robot_text "${replaced}" PARENT_SCOPE)
endfunction()
string(FIND "${vigil_robot_text}" "\n[robot]\n" vigil_robot_start)
if(vigil_robot_start EQUAL -1)
  message(FATAL_ERROR "packaging: config/robot-p3at.toml has no [robot] table")
endif()
string(SUBSTRING "${vigil_robot_text}" ${vigil_robot_start} -1 vigil_robot_text)
vigil_replace_once("device = \"/dev/ttyUSB0\"" "device = \"/dev/vigil-base\"")
vigil_replace_once("# Prefer /dev/v4l/by-id/... : /dev/videoN can change between boots.\ndevice = \"/dev/video0\""
                   "# /dev/vigil-camera: the USB camera (70-vigil.rules); with several cameras\n# give /dev/v4l/by-id/... (/dev/videoN can change between boots).\ndevice = \"/dev/vigil-camera\"")
file(READ ${VIGIL_PACKAGING_DIR}/robot-header.toml vigil_robot_header)
file(GENERATE OUTPUT ${VIGIL_PACKAGING_BINARY_DIR}/etc/robot.toml CONTENT "${vigil_robot_header}${vigil_robot_text}")

# ---- Documentation: copyright, changelog, manual page ------------------------
string(TIMESTAMP VIGIL_CHANGELOG_DATE "%a, %d %b %Y %H:%M:%S +0000" UTC)  # honours SOURCE_DATE_EPOCH
set(VIGIL_DEB_VERSION ${PROJECT_VERSION})
configure_file(${VIGIL_PACKAGING_DIR}/changelog.in ${VIGIL_PACKAGING_BINARY_DIR}/changelog @ONLY)
find_program(VIGIL_GZIP gzip REQUIRED)
# gzip -n: no name or time stamp inside, the same bytes every build.
add_custom_command(OUTPUT ${VIGIL_PACKAGING_BINARY_DIR}/changelog.gz ${VIGIL_PACKAGING_BINARY_DIR}/vigil.1.gz
  COMMAND ${VIGIL_GZIP} -9nc ${VIGIL_PACKAGING_BINARY_DIR}/changelog > ${VIGIL_PACKAGING_BINARY_DIR}/changelog.gz
  COMMAND ${VIGIL_GZIP} -9nc ${VIGIL_PACKAGING_DIR}/vigil.1 > ${VIGIL_PACKAGING_BINARY_DIR}/vigil.1.gz
  DEPENDS ${VIGIL_PACKAGING_BINARY_DIR}/changelog ${VIGIL_PACKAGING_DIR}/vigil.1
  COMMENT "packaging: changelog.gz, vigil.1.gz")
add_custom_target(vigil_package_files ALL DEPENDS ${VIGIL_PACKAGING_BINARY_DIR}/changelog.gz
                  ${VIGIL_PACKAGING_BINARY_DIR}/vigil.1.gz)

# ---- Install rules (what the package holds) ----------------------------------
# Relative destinations go under CPACK_PACKAGING_INSTALL_PREFIX (/usr); /etc
# and /var are absolute, as Debian has them.
install(TARGETS vigil RUNTIME DESTINATION bin)
# A stripped package binary also loses the compilers' .comment notes, as
# dh_strip does (lintian binary-has-unneeded-section); the build ID stays.
install(CODE "if(CMAKE_INSTALL_DO_STRIP)
  execute_process(COMMAND \"${CMAKE_OBJCOPY}\" --remove-section=.comment
                  \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/bin/vigil\" COMMAND_ERROR_IS_FATAL ANY)
endif()")
install(FILES ${VIGIL_PACKAGING_BINARY_DIR}/etc/robot.toml ${PROJECT_SOURCE_DIR}/config/anomaly.toml
        DESTINATION /etc/vigil)
set(vigil_camera_files ${PROJECT_SOURCE_DIR}/config/cameras/catadioptric-example.toml
    ${PROJECT_SOURCE_DIR}/config/cameras/equirect-360.toml)
install(FILES ${vigil_camera_files} DESTINATION /etc/vigil/cameras)
install(DIRECTORY DESTINATION /var/lib/vigil)
install(FILES ${VIGIL_PACKAGING_DIR}/vigil.service DESTINATION lib/systemd/system)
install(FILES ${VIGIL_PACKAGING_DIR}/70-vigil.rules DESTINATION lib/udev/rules.d)
install(FILES ${VIGIL_PACKAGING_DIR}/copyright ${VIGIL_PACKAGING_BINARY_DIR}/changelog.gz
        DESTINATION share/doc/vigil)
install(FILES ${VIGIL_PACKAGING_BINARY_DIR}/vigil.1.gz DESTINATION share/man/man1)
install(FILES ${VIGIL_PACKAGING_DIR}/lintian-overrides DESTINATION share/lintian/overrides RENAME vigil)

# Every file under /etc is a conffile: dpkg keeps the operator's edits on
# upgrade (and asks when both changed) and removes them only on purge.
set(vigil_conffiles /etc/vigil/robot.toml /etc/vigil/anomaly.toml)
foreach(f IN LISTS vigil_camera_files)
  get_filename_component(name ${f} NAME)
  list(APPEND vigil_conffiles /etc/vigil/cameras/${name})
endforeach()
list(JOIN vigil_conffiles "\n" vigil_conffiles_text)
file(WRITE ${VIGIL_PACKAGING_BINARY_DIR}/control/conffiles "${vigil_conffiles_text}\n")
foreach(script postinst prerm postrm)
  # CPack takes the control files as they are: copied with their mode.
  file(COPY ${VIGIL_PACKAGING_DIR}/debian/${script} DESTINATION ${VIGIL_PACKAGING_BINARY_DIR}/control
       FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endforeach()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${VIGIL_PACKAGING_DIR}/debian/postinst
             ${VIGIL_PACKAGING_DIR}/debian/prerm ${VIGIL_PACKAGING_DIR}/debian/postrm)

# ---- The target architecture and the dependencies -----------------------------
# From the toolchain (CMAKE_SYSTEM_PROCESSOR), not from the build machine:
# the cross-aarch64 preset builds an arm64 package on amd64.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(VIGIL_DEB_ARCHITECTURE amd64)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64|ARM64)$")
  set(VIGIL_DEB_ARCHITECTURE arm64)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(armv7.*|armv6.*|arm|armhf)$")
  set(VIGIL_DEB_ARCHITECTURE armhf)
else()
  set(VIGIL_DEB_ARCHITECTURE "")  # packaging is not offered for it
  message(STATUS "packaging: no Debian architecture for CMAKE_SYSTEM_PROCESSOR '${CMAKE_SYSTEM_PROCESSOR}'")
endif()

# The libraries' packages. Natively dpkg-shlibdeps reads them off the binary
# (the exact versions of the build machine's libraries). Cross-building it
# cannot (the sysroot is unpacked, not installed in a dpkg database), so the
# list is written out: what dpkg-shlibdeps gives for the amd64 binary on
# Debian 12, the same package names on every architecture. The package test
# (tests/package) fails when the two lists differ.
set(VIGIL_DEB_LIBRARY_DEPENDS
    "libc6 (>= 2.35), libfmt9 (>= 9.1.0+ds1), libgcc-s1 (>= 4.0), libgpiod2 (>= 1.1), \
libkissfft-float131 (>= 131+git20201106.cc862cb), libopencv-core406 (>= 4.6.0+dfsg), \
libopencv-imgcodecs406 (>= 4.6.0+dfsg), libopencv-imgproc406 (>= 4.6.0+dfsg), \
libopencv-video406 (>= 4.6.0+dfsg), libopencv-videoio406 (>= 4.6.0+dfsg), libspdlog1.10-fmt9, \
libstdc++6 (>= 11), libtomlplusplus3 (>= 3.2.0), zlib1g (>= 1:1.2.11.dfsg)")
# postinst's useradd/groupadd/usermod.
set(VIGIL_DEB_TOOL_DEPENDS "passwd")
find_program(VIGIL_DPKG_SHLIBDEPS dpkg-shlibdeps)
if(NOT CMAKE_CROSSCOMPILING AND VIGIL_DPKG_SHLIBDEPS)
  set(vigil_shlibdeps_default ON)
else()
  set(vigil_shlibdeps_default OFF)
endif()
option(VIGIL_DEB_SHLIBDEPS "Compute the .deb's library dependencies with dpkg-shlibdeps (native builds)"
       ${vigil_shlibdeps_default})

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME vigil)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR "Vigil")
set(CPACK_PACKAGE_CONTACT "${VIGIL_PACKAGE_MAINTAINER}")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "patrol-robot firmware: teach-and-repeat with anomaly alarms")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_PACKAGE_DIRECTORY ${PROJECT_BINARY_DIR}/package)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # vigil_0.1.0_amd64.deb
set(CPACK_DEBIAN_PACKAGE_NAME vigil)
set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE ${VIGIL_DEB_ARCHITECTURE})
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${VIGIL_PACKAGE_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# The summary above is its first line; CPack indents these lines and turns
# the empty one into the paragraph mark.
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION
    "Vigil runs on a patrol robot's onboard computer: taught a route once with a
gamepad, it patrols it again and again, steering by a panoramic camera, and
raises an alarm (lamp, siren, a snapshot in the event log) when something on
the route is new.

The package installs the firmware, the robot's configuration in /etc/vigil,
a hardened systemd service (not enabled) whose watchdog the safety task
feeds, a system user for it, and udev rules for stable device names.
")
if(VIGIL_DEB_SHLIBDEPS)
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)  # appended to the list below
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "${VIGIL_DEB_TOOL_DEPENDS}")
else()
  set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS OFF)
  set(CPACK_DEBIAN_PACKAGE_DEPENDS "${VIGIL_DEB_LIBRARY_DEPENDS}, ${VIGIL_DEB_TOOL_DEPENDS}")
endif()
# udev and systemd are what the rules and the unit are for; the package
# installs and its tools run without them (a container, a chroot).
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "udev, systemd")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${VIGIL_PACKAGING_BINARY_DIR}/control/conffiles;${VIGIL_PACKAGING_BINARY_DIR}/control/postinst;\
${VIGIL_PACKAGING_BINARY_DIR}/control/prerm;${VIGIL_PACKAGING_BINARY_DIR}/control/postrm")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
# Directories root:root 0755 whatever the build machine's umask.
set(CPACK_INSTALL_DEFAULT_DIRECTORY_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE
    WORLD_READ WORLD_EXECUTE)
set(CPACK_DEBIAN_COMPRESSION_TYPE xz)
if(VIGIL_DEB_ARCHITECTURE)
  include(CPack)
endif()
