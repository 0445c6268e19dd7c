# Host tools built from the same core as the firmware.
# recording/: the recording CSV and output CSV formats (reader and writer), used by tools and elbowd.
elbowcal_library(elbowcal_recording "${CMAKE_CURRENT_SOURCE_DIR}/recording" DEPS elbowcal_core)
# convert/: readers of vendor and generic files and the pairing/resampling of elbow-convert (docs/convert.md).
elbowcal_library(elbowcal_convert "${CMAKE_CURRENT_SOURCE_DIR}/convert" DEPS elbowcal_recording elbowcal_core)

function(elbowcal_tool name source)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${source}")
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${ARGN})
    install(TARGETS ${name} RUNTIME DESTINATION bin)
  endif()
endfunction()

elbowcal_tool(elbow-replay elbow_replay.cpp elbowcal_recording elbowcal_core)
elbowcal_tool(elbow-sim elbow_sim.cpp elbowcal_recording elbowcal_sim elbowcal_core)
elbowcal_tool(elbow-convert elbow_convert.cpp elbowcal_convert elbowcal_recording elbowcal_core)

set(ELBOWCAL_BROAD_CLI "${CMAKE_CURRENT_SOURCE_DIR}/broad/cli/elbow_broad.cpp")
if(ELBOWCAL_BUILD_HOST_TOOLS AND EXISTS "${ELBOWCAL_BROAD_CLI}")
  enable_language(C)  # FindHDF5 probes the C compiler wrapper
  find_package(HDF5 REQUIRED COMPONENTS C)
  elbowcal_library(elbowcal_broad "${CMAKE_CURRENT_SOURCE_DIR}/broad" DEPS elbowcal_core ${HDF5_C_LIBRARIES})
  target_include_directories(elbowcal_broad SYSTEM PUBLIC ${HDF5_C_INCLUDE_DIRS})
  elbowcal_tool(elbow-broad broad/cli/elbow_broad.cpp elbowcal_broad elbowcal_core)
endif()

# elbow-plot (tools/plot/elbow_plot.py, docs/plot.md): figures and the range-of-motion report, Python 3
# with Debian's numpy and matplotlib. Its own install component, left out of the default install and so
# of the .deb (the wearable needs no matplotlib; scripts/package.sh checks that every /usr/bin file is an
# ELF of the package's architecture):
#   cmake --install build/host-release --component plot [--prefix DIR]   ->   DIR/bin/elbow-plot
install(PROGRAMS "${CMAKE_CURRENT_SOURCE_DIR}/plot/elbow_plot.py" DESTINATION bin RENAME elbow-plot
        COMPONENT plot EXCLUDE_FROM_ALL)
