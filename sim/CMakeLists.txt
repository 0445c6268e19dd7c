# sim/: the simulator of an IMU pair across a 2-DoF elbow. OS-free, used by elbow-sim and elbowd --simulate.
elbowcal_library(elbowcal_sim "${CMAKE_CURRENT_SOURCE_DIR}" DEPS elbowcal_core)
