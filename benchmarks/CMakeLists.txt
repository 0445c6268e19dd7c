# One Google Benchmark executable per benchmarks/bench_*.cpp. A file without its own main (no
# BENCHMARK_MAIN() or int main) gets benchmark_main.
find_package(benchmark REQUIRED)
file(GLOB ELBOWCAL_BENCH_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp")
foreach(src IN LISTS ELBOWCAL_BENCH_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE elbowcal_core elbowcal_sim benchmark::benchmark)
  file(STRINGS "${src}" _has_main REGEX "BENCHMARK_MAIN|int main")
  if(NOT _has_main)
    target_link_libraries(${name} PRIVATE benchmark::benchmark_main)
  endif()
endforeach()
