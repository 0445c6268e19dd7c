# hal/: narrow hardware interfaces (no chip knowledge) and their Linux implementations.
elbowcal_library(elbowcal_hal "${CMAKE_CURRENT_SOURCE_DIR}" DEPS Threads::Threads)
