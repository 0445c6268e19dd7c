# One Google Benchmark executable per benchmarks/bench_*.cpp.
find_package(benchmark REQUIRED)
file(GLOB ELBOWCAL_BENCH_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp")
foreach(src IN LISTS ELBOWCAL_BENCH_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE elbowcal_core elbowcal_sim benchmark::benchmark)
endforeach()
