# hal/: narrow hardware interfaces (no chip knowledge) and their Linux implementations.
elbowcal_library(elbowcal_hal "${CMAKE_CURRENT_SOURCE_DIR}" DEPS Threads::Threads)

# libgpiod: the 1.6 (v1) and 2.x APIs differ completely and the headers carry no version macro, so
# the pkg-config version picks the source file (hal/gpiod/, outside the src/ glob) and the define.
pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod)
if(GPIOD_VERSION VERSION_GREATER_EQUAL 2.0)
  set(ELBOWCAL_GPIOD_API 2)
elseif(GPIOD_VERSION VERSION_GREATER_EQUAL 1.5)
  set(ELBOWCAL_GPIOD_API 1)
else()
  message(FATAL_ERROR "libgpiod ${GPIOD_VERSION} is too old: need 1.5/1.6 (bias flags) or 2.x")
endif()
message(STATUS "elbowcal_hal: libgpiod ${GPIOD_VERSION}, API v${ELBOWCAL_GPIOD_API}")
target_sources(elbowcal_hal PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/gpiod/gpiod_v${ELBOWCAL_GPIOD_API}.cpp")
target_compile_definitions(elbowcal_hal PRIVATE ELBOWCAL_GPIOD_API=${ELBOWCAL_GPIOD_API})
# For host_tests/test_hal_linux_devices.cpp, which checks that the library built is this API.
set(ELBOWCAL_GPIOD_API ${ELBOWCAL_GPIOD_API} PARENT_SCOPE)
target_link_libraries(elbowcal_hal PRIVATE PkgConfig::GPIOD)

# Without libgpiod 2.x the v2 source is never compiled; this target at least syntax-checks it with
# the project's warnings against the 2.x declarations it uses (hal/gpiod/v2_api/gpiod.h).
if(ELBOWCAL_GPIOD_API EQUAL 1)
  add_custom_target(elbowcal_gpiod_v2_syntax
    COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -Wall -Wextra -Wpedantic -Wshadow -Wconversion
            -Wno-sign-conversion -Werror -DELBOWCAL_GPIOD_API=2
            -I${CMAKE_CURRENT_SOURCE_DIR}/gpiod/v2_api -I${CMAKE_CURRENT_SOURCE_DIR}/include
            ${CMAKE_CURRENT_SOURCE_DIR}/gpiod/gpiod_v2.cpp
    COMMENT "Syntax check of hal/gpiod/gpiod_v2.cpp against the libgpiod 2.x API declarations"
    VERBATIM)
endif()
