# Parser fuzzers (libFuzzer, clang only): tests/fuzz/fuzz_<parser>.cpp defines
# LLVMFuzzerTestOneInput and links vigil_drivers_hw; its seed corpus is
# tests/fuzz/corpus/<parser>/.
file(GLOB VIGIL_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(fuzz_source IN LISTS VIGIL_FUZZERS)
  get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
  add_executable(${fuzz_name} ${fuzz_source})
  target_compile_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${fuzz_name} PRIVATE vigil_drivers_hw)
  vigil_target_warnings(${fuzz_name})
endforeach()
