# One Google Benchmark executable per benchmarks/bench_*.cpp. A file without its own main (no
# BENCHMARK_MAIN() or int main) gets benchmark_main.
find_package(benchmark REQUIRED)
file(GLOB ELBOWCAL_BENCH_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp")
foreach(src IN LISTS ELBOWCAL_BENCH_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE elbowcal_core elbowcal_sim benchmark::benchmark)
  # Driver and firmware figures (bench_driver_*) need the chip models and the simulated board.
  if(name MATCHES "^bench_driver_" AND TARGET elbowcal_firmware)
    target_link_libraries(${name} PRIVATE elbowcal_firmware elbowcal_drivers elbowcal_hal)
  endif()
  file(STRINGS "${src}" _has_main REGEX "BENCHMARK_MAIN|int main")
  if(NOT _has_main)
    target_link_libraries(${name} PRIVATE benchmark::benchmark_main)
  endif()
endforeach()
