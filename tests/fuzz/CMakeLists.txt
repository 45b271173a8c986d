# Parser fuzzers (libFuzzer, clang only): tests/fuzz/fuzz_<parser>.cpp defines
# LLVMFuzzerTestOneInput and links vigil_drivers_hw; its seed corpus is
# tests/fuzz/corpus/<parser>/ (an optional libFuzzer dictionary beside it:
# tests/fuzz/<parser>.dict).
#
# Built by the fuzz preset (clang-14; VIGIL_SANITIZERS there adds
# fuzzer-no-link so the library code is coverage-instrumented too):
#   cmake --preset fuzz && cmake --build --preset fuzz      (target vigil_fuzzers)
#   ctest --preset fuzz      each fuzzer over its committed corpus once (label fuzz)
#   scripts/run-fuzzers      each fuzzer for a bounded time on a scratch copy of its corpus
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "VIGIL_BUILD_FUZZERS needs clang (libFuzzer): use the fuzz preset")
endif()
add_custom_target(vigil_fuzzers)
file(GLOB VIGIL_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(fuzz_source IN LISTS VIGIL_FUZZERS)
  get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" parser ${fuzz_name})
  add_executable(${fuzz_name} ${fuzz_source})
  target_compile_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${fuzz_name} PRIVATE vigil_drivers_hw)
  vigil_target_warnings(${fuzz_name})
  add_dependencies(vigil_fuzzers ${fuzz_name})
  # Regression: every committed seed once (-runs=0 runs the inputs given and
  # stops); a seed that crashes fails the test.
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${parser})
  if(EXISTS ${corpus})
    add_test(NAME fuzz_corpus.${parser} COMMAND ${fuzz_name} -runs=0 ${corpus})
    set_tests_properties(fuzz_corpus.${parser} PROPERTIES LABELS fuzz TIMEOUT 120)
  endif()
endforeach()
