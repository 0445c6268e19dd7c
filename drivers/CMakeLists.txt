# drivers/: chip drivers and register-level chip models written against hal/ interfaces. No Linux.
elbowcal_library(elbowcal_drivers "${CMAKE_CURRENT_SOURCE_DIR}" DEPS elbowcal_hal elbowcal_core)
