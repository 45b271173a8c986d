# The Debian package and its service (cmake/VigilPackaging.cmake,
# packaging/, docs/packaging.md), label package:
#   package.unit_security  systemd-analyze security --offline=yes on
#                          vigil.service: exposure at most 3.0
#   package.install        cpack, then dpkg --root into a throwaway root:
#                          files, conffiles, user, unit, remove, purge
# Each is SKIPPED (exit 77) where its tools or root are missing. The install
# packages this build's binary: only in a native build without sanitizers.
add_test(NAME package.unit_security
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/unit-security ${PROJECT_SOURCE_DIR}/packaging/vigil.service 3.0)
set_tests_properties(package.unit_security PROPERTIES LABELS package SKIP_RETURN_CODE 77 TIMEOUT 60)

if(NOT VIGIL_SANITIZERS AND NOT CMAKE_CROSSCOMPILING AND VIGIL_DEB_ARCHITECTURE)
  add_test(NAME package.install COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install-test ${PROJECT_BINARY_DIR})
  set_tests_properties(package.install PROPERTIES LABELS package SKIP_RETURN_CODE 77 TIMEOUT 300
    # The list cross builds use, compared with what dpkg-shlibdeps computes here.
    ENVIRONMENT "VIGIL_DEB_LIBRARY_DEPENDS=${VIGIL_DEB_LIBRARY_DEPENDS}"
    # cpack writes its own tree (_CPack_Packages) in the build folder.
    RESOURCE_LOCK vigil_cpack)
endif()
