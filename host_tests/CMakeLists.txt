# One GoogleTest executable per host_tests/test_*.cpp, each test registered with CTest.
find_package(GTest REQUIRED)
include(GoogleTest)

set(ELBOWCAL_TEST_LIBS elbowcal_core elbowcal_sim elbowcal_recording elbowcal_hal elbowcal_drivers)
if(TARGET elbowcal_broad)
  list(APPEND ELBOWCAL_TEST_LIBS elbowcal_broad)
endif()
if(TARGET elbowcal_firmware)
  list(APPEND ELBOWCAL_TEST_LIBS elbowcal_firmware)
endif()

file(GLOB ELBOWCAL_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
foreach(src IN LISTS ELBOWCAL_TEST_SOURCES)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE ${ELBOWCAL_TEST_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    ELBOWCAL_SHARED_DATA_DIR="${ELBOWCAL_SHARED_DATA_DIR}"
    ELBOWCAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    ELBOWCAL_BINARY_DIR="${CMAKE_BINARY_DIR}")
  # Under an emulator (cross builds) discovery would run the binary at build time; list at test time.
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 120
                       PROPERTIES LABELS "host" TIMEOUT 600)
endforeach()

# CLI tests run the built tools: build them with any test target.
foreach(tool elbow-sim elbow-replay elbow-broad elbowd)
  if(TARGET ${tool})
    foreach(src IN LISTS ELBOWCAL_TEST_SOURCES)
      get_filename_component(name "${src}" NAME_WE)
      add_dependencies(${name} ${tool})
    endforeach()
  endif()
endforeach()
