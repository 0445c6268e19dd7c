# The Python module `elbowcal` (pybind11, Debian's pybind11-dev and python3-dev; docs/python.md) and its
# pytest suite. Host builds only, and not under the sanitizers: an instrumented extension cannot be
# loaded by the uninstrumented python3 without preloading the sanitizer runtime.
if(NOT ELBOWCAL_BUILD_HOST_TOOLS OR CMAKE_CROSSCOMPILING)
  return()
endif()
if(ELBOWCAL_SANITIZE)
  message(STATUS "elbowcal Python module: skipped under ELBOWCAL_SANITIZE=${ELBOWCAL_SANITIZE} "
                 "(python3 would need the sanitizer runtime preloaded)")
  return()
endif()

# Debian's python3 (/usr/bin/python3) first: its numpy, pytest and dev headers are the ones
# install-deps.sh installs, whatever other python3 is on PATH.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "elbowcal Python module: skipped (pybind11 not found; scripts/install-deps.sh installs "
                 "pybind11-dev and python3-dev)")
  return()
endif()
message(STATUS "elbowcal Python module: pybind11 ${pybind11_VERSION}, ${Python_EXECUTABLE}")

# A shared module needs position-independent code: PIC copies of the core and recording libraries,
# compiled from the same sources with the same flags, so the firmware's and the tools' own libraries
# keep their code generation.
function(elbowcal_pic_copy name of)
  get_target_property(_sources ${of} SOURCES)
  get_target_property(_includes ${of} INCLUDE_DIRECTORIES)
  add_library(${name} STATIC EXCLUDE_FROM_ALL ${_sources})
  target_include_directories(${name} PUBLIC ${_includes})
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(${name} PUBLIC ${ARGN})
endfunction()
elbowcal_pic_copy(elbowcal_core_pic elbowcal_core Eigen3::Eigen)
elbowcal_pic_copy(elbowcal_recording_pic elbowcal_recording elbowcal_core_pic)

pybind11_add_module(elbowcal_python NO_EXTRAS elbowcal_module.cpp)
set_target_properties(elbowcal_python PROPERTIES OUTPUT_NAME elbowcal
                      LIBRARY_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/python")
target_link_libraries(elbowcal_python PRIVATE elbowcal_recording_pic elbowcal_core_pic)

# pytest (Debian's python3-pytest) with the module's directory on PYTHONPATH. The tests compare against
# the built elbow-replay, elbow-sim and elbow-broad (those present) and ../shared/data (when present).
if(ELBOWCAL_BUILD_TESTS)
  set(_env "PYTHONPATH=${CMAKE_BINARY_DIR}/python" "ELBOWCAL_BIN=${CMAKE_BINARY_DIR}/tools"
           "ELBOWCAL_SHARED_DATA=${ELBOWCAL_SHARED_DATA_DIR}" "PYTHONDONTWRITEBYTECODE=1")
  # run_pytest.py exits 77 (skipped) when pytest or numpy is missing.
  add_test(NAME python_module
           COMMAND "${Python_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/tests/run_pytest.py"
                   "${CMAKE_CURRENT_SOURCE_DIR}/tests" -p no:cacheprovider -q)
  set_tests_properties(python_module PROPERTIES ENVIRONMENT "${_env}" SKIP_RETURN_CODE 77
                       LABELS "host;python" TIMEOUT 600)
  add_dependencies(elbowcal_python elbow-replay elbow-sim)
  if(TARGET elbow-broad)
    add_dependencies(elbowcal_python elbow-broad)
  endif()
endif()
