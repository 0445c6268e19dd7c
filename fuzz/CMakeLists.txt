# libFuzzer targets; configure with clang++-14 and -DELBOWCAL_FUZZ=ON (preset "fuzz").
file(GLOB ELBOWCAL_FUZZ_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp")
foreach(src IN LISTS ELBOWCAL_FUZZ_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE elbowcal_recording elbowcal_core)
endforeach()
