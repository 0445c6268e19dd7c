# core/: the algorithm. Knows no OS: no files, threads, clocks or printing.
elbowcal_library(elbowcal_core "${CMAKE_CURRENT_SOURCE_DIR}" DEPS Eigen3::Eigen)
