# One GoogleTest executable per host_tests/test_*.cpp, each test registered with CTest.
find_package(GTest REQUIRED)
include(GoogleTest)

set(ELBOWCAL_TEST_LIBS elbowcal_core elbowcal_sim elbowcal_recording elbowcal_hal elbowcal_drivers)
if(TARGET elbowcal_broad)
  list(APPEND ELBOWCAL_TEST_LIBS elbowcal_broad)
endif()
if(TARGET elbowcal_convert)
  list(APPEND ELBOWCAL_TEST_LIBS elbowcal_convert)
endif()
if(TARGET elbowcal_firmware)
  list(APPEND ELBOWCAL_TEST_LIBS elbowcal_firmware)
endif()

# Cross builds run the tests under CMAKE_CROSSCOMPILING_EMULATOR (qemu-user). The tests get it too
# (test_emulator.hpp): those that start the built programs run them through it, and timing/stress tests
# scale their deadlines or work by ELBOWCAL_TEST_EMULATOR_SLOWDOWN. Host builds: "" and 1.
set(ELBOWCAL_TEST_EMULATOR_SLOWDOWN 10 CACHE STRING
    "Cross builds: how much slower the emulated CPU is for the tests (integer >= 1; test_emulator.hpp)")
set(_elbowcal_test_emulator "")
set(_elbowcal_test_slowdown 1)
if(CMAKE_CROSSCOMPILING_EMULATOR)
  foreach(_word IN LISTS CMAKE_CROSSCOMPILING_EMULATOR)
    if(_word MATCHES " ")
      message(FATAL_ERROR "host_tests: emulator argument '${_word}' contains a space; "
                          "the tests receive the emulator as space-separated words")
    endif()
  endforeach()
  list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " _elbowcal_test_emulator)
  set(_elbowcal_test_slowdown ${ELBOWCAL_TEST_EMULATOR_SLOWDOWN})
endif()

file(GLOB ELBOWCAL_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
foreach(src IN LISTS ELBOWCAL_TEST_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE ${ELBOWCAL_TEST_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    ELBOWCAL_SHARED_DATA_DIR="${ELBOWCAL_SHARED_DATA_DIR}"
    ELBOWCAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    ELBOWCAL_BINARY_DIR="${CMAKE_BINARY_DIR}"
    ELBOWCAL_TEST_EMULATOR="${_elbowcal_test_emulator}"
    ELBOWCAL_TEST_SLOWDOWN=${_elbowcal_test_slowdown})
  # Under an emulator (cross builds) discovery would run the binary at build time; list at test time.
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS "host" TIMEOUT 600)
endforeach()

# The libgpiod API the hal was built against (hal/CMakeLists.txt), for HalGpio.ApiVersionMatchesTheBuild.
if(TARGET test_hal_linux_devices AND DEFINED ELBOWCAL_GPIOD_API)
  target_compile_definitions(test_hal_linux_devices PRIVATE ELBOWCAL_GPIOD_API=${ELBOWCAL_GPIOD_API})
endif()

# CLI tests run the built tools: build them with any test target.
foreach(tool elbow-sim elbow-replay elbow-convert elbow-broad elbowd)
  if(TARGET ${tool})
    foreach(src IN LISTS ELBOWCAL_TEST_SOURCES)
      get_filename_component(name "${src}" NAME_WE)
      add_dependencies(${name} ${tool})
    endforeach()
  endif()
endforeach()

# The real-rig report (scripts/rig_report.py, docs/real-rigs.md) against its committed baseline: fails on a
# regression of any recording's figures, skips (77) without ../shared/data/rig. It runs the built
# elbow-replay directly, so host builds only (outputs are bit-identical across targets anyway).
find_program(ELBOWCAL_PYTHON3 python3)
if(ELBOWCAL_PYTHON3 AND TARGET elbow-replay AND NOT CMAKE_CROSSCOMPILING)
  add_test(NAME rig_report
           COMMAND "${ELBOWCAL_PYTHON3}" "${CMAKE_SOURCE_DIR}/scripts/rig_report.py" "${ELBOWCAL_SHARED_DATA_DIR}/rig"
                   --build "${CMAKE_BINARY_DIR}" --check "${CMAKE_SOURCE_DIR}/host_tests/data/rig_baseline.json"
                   --skip-if-absent)
  set_tests_properties(rig_report PROPERTIES SKIP_RETURN_CODE 77 LABELS "host;data" TIMEOUT 300)
  # The same recordings with a constant gyro bias of about 2 deg/s per axis: no confident row beyond
  # 15 deg (docs/real-rigs.md, "Biased gyros").
  add_test(NAME rig_report_biased
           COMMAND "${ELBOWCAL_PYTHON3}" "${CMAKE_SOURCE_DIR}/scripts/rig_report.py" "${ELBOWCAL_SHARED_DATA_DIR}/rig"
                   --build "${CMAKE_BINARY_DIR}" --gyro-bias-dps 2 --fail-on-far --skip-if-absent)
  set_tests_properties(rig_report_biased PROPERTIES SKIP_RETURN_CODE 77 LABELS "host;data" TIMEOUT 300)
endif()

# elbow-plot (tools/plot, docs/plot.md): unit tests of the range-of-motion and repetition computation,
# and the CLI end to end on a short elbow-sim -> elbow-replay run (figure and report written and
# non-trivial, -o never overwrites, a missing column fails naming file, line and column). Debian's
# python3 (/usr/bin/python3) first: python3-numpy and python3-matplotlib are installed for it, whatever
# other python3 is on PATH. Host builds only (the test runs the built tools directly).
find_program(ELBOWCAL_PLOT_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(ELBOWCAL_PLOT_PYTHON3 NAMES python3)
if(ELBOWCAL_PLOT_PYTHON3 AND TARGET elbow-replay AND TARGET elbow-sim AND NOT CMAKE_CROSSCOMPILING)
  add_test(NAME plot_unit
           COMMAND "${ELBOWCAL_PLOT_PYTHON3}" "${CMAKE_SOURCE_DIR}/tools/plot/test_elbow_plot.py")
  add_test(NAME plot_cli
           COMMAND "${ELBOWCAL_PLOT_PYTHON3}" "${CMAKE_SOURCE_DIR}/tools/plot/test_elbow_plot_cli.py"
                   --bin "$<TARGET_FILE_DIR:elbow-replay>" --plot "${CMAKE_SOURCE_DIR}/tools/plot/elbow_plot.py")
  set_tests_properties(plot_unit plot_cli PROPERTIES LABELS "host;plot" TIMEOUT 300)
endif()

# scripts/rig_axis_check.py (docs/real-rigs.md, "RING rigid s2s4: what its gyros determine") on synthetic
# RING-style recordings of a known joint. Debian's python3 for python3-numpy.
if(ELBOWCAL_PLOT_PYTHON3 AND NOT CMAKE_CROSSCOMPILING)
  add_test(NAME rig_axis_check
           COMMAND "${ELBOWCAL_PLOT_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_rig_axis_check.py")
  set_tests_properties(rig_axis_check PROPERTIES LABELS "host;scripts" TIMEOUT 120)
endif()

# The live web view (docs/live-view.md): elbowd --simulate --http on a free loopback port, its
# endpoints, bad requests, the client limit, a stalled client and the re-zero token
# (test_live_view.py); the page rendered in headless Chromium, skipped (77) without chromium
# (test_live_view_page.py). Host builds only: they start the built elbowd directly.
if(ELBOWCAL_PYTHON3 AND TARGET elbowd AND NOT CMAKE_CROSSCOMPILING)
  add_test(NAME live_view
           COMMAND "${ELBOWCAL_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/live_view/test_live_view.py"
                   --elbowd "$<TARGET_FILE:elbowd>")
  add_test(NAME live_view_page
           COMMAND "${ELBOWCAL_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/live_view/test_live_view_page.py"
                   --elbowd "$<TARGET_FILE:elbowd>")
  set_tests_properties(live_view live_view_page PROPERTIES LABELS "host;live_view" TIMEOUT 300
                       SKIP_RETURN_CODE 77)
endif()
