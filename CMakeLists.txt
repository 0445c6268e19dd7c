cmake_minimum_required(VERSION 3.25)
project(elbowcal VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(ELBOWCAL_WERROR "Treat warnings as errors" OFF)
option(ELBOWCAL_BUILD_TESTS "Build host_tests" ON)
option(ELBOWCAL_BUILD_BENCHMARKS "Build Google Benchmark targets" ON)
option(ELBOWCAL_BUILD_HOST_TOOLS "Build host-only tools (elbow-broad needs HDF5)" ON)
option(ELBOWCAL_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
set(ELBOWCAL_SANITIZE "" CACHE STRING "Sanitizers, e.g. address,undefined or thread")

# Same arithmetic on every host: no FMA contraction, so a recording replays bit-identically on the
# device (aarch64/armhf) and on an x86 laptop.
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -ffp-contract=off)
# Eigen's NEON kernels call fused multiply-add intrinsics directly (vfmaq) and reduce in a different
# order than SSE or scalar code, which -ffp-contract=off cannot stop: scalar Eigen on every target.
add_compile_definitions(EIGEN_DONT_VECTORIZE)
if(ELBOWCAL_WERROR)
  add_compile_options(-Werror)
endif()
if(ELBOWCAL_SANITIZE)
  # GCC 12 gives false positives once the sanitizers' instrumentation changes inlining:
  # -Wmaybe-uninitialized inside libstdc++ (<regex>, std::function), and -Wmismatched-new-delete on
  # the tests' counting operator new/delete pair (malloc/free). Both stay on in normal builds.
  add_compile_options(-fsanitize=${ELBOWCAL_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all
                      -Wno-maybe-uninitialized -Wno-mismatched-new-delete)
  add_link_options(-fsanitize=${ELBOWCAL_SANITIZE})
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_SOURCE_DIR}/cmake")
include(ElbowcalLibrary)

# Where the shared data lives for tests that use it (they skip when it is absent).
set(ELBOWCAL_SHARED_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Shared recordings")

add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(hal)
add_subdirectory(drivers)
add_subdirectory(tools)
add_subdirectory(firmware)

if(ELBOWCAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(host_tests)
endif()
# After enable_testing(): the module's pytest suite is a CTest test.
add_subdirectory(python)
if(ELBOWCAL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(ELBOWCAL_FUZZ)
  add_subdirectory(fuzz)
endif()
include(Packaging)
