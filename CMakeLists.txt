cmake_minimum_required(VERSION 3.20)
project(dem_chute VERSION 0.1.0 LANGUAGES CXX)

option(DEM_OPENMP "Parallel stages with OpenMP" ON)
option(DEM_NATIVE "Compile for this machine's instruction set (-march=native)" ON)
option(DEM_SANITIZE "Address and undefined-behaviour sanitizers" OFF)
option(DEM_WERROR "Treat warnings as errors" OFF)
option(DEM_BUILD_TESTS "Build the doctest suites" ON)
option(DEM_BUILD_BENCH "Build the Google Benchmark suites" ON)
# Profile-guided optimisation (tools/build_pgo.sh runs both stages): "generate" builds
# instrumented binaries that record into <build>/pgo-profile, "use" builds from that record.
set(DEM_PGO "" CACHE STRING "Profile-guided optimisation stage: empty, generate or use")
set_property(CACHE DEM_PGO PROPERTY STRINGS "" generate use)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
if(DEM_OPENMP)
  find_package(OpenMP REQUIRED)
endif()

# Warnings and options for our own targets only.
add_library(dem_options INTERFACE)
add_library(dem::options ALIAS dem_options)
target_compile_options(dem_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
# GCC 12's AVX-512 headers fill unused lanes from _mm256_undefined_pd, which it then calls "maybe
# uninitialized" wherever Eigen's vector reductions inline them: some forty warnings, none in our code.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13 AND DEM_NATIVE)
  target_compile_options(dem_options INTERFACE -Wno-maybe-uninitialized)
endif()
# sqrt without the errno branch (we never read errno); results are unchanged.
target_compile_options(dem_options INTERFACE -fno-math-errno -fopenmp-simd)
if(DEM_WERROR)
  target_compile_options(dem_options INTERFACE -Werror)
endif()
if(DEM_NATIVE)
  target_compile_options(dem_options INTERFACE -march=native)
endif()
if(DEM_SANITIZE)
  target_compile_options(dem_options INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(dem_options INTERFACE -fsanitize=address,undefined)
endif()
if(DEM_OPENMP)
  target_link_libraries(dem_options INTERFACE OpenMP::OpenMP_CXX)
endif()
set(DEM_PGO_DIR "${CMAKE_BINARY_DIR}/pgo-profile")
if(DEM_PGO STREQUAL "generate")
  # Atomic counters: the training runs use OpenMP threads.
  target_compile_options(dem_options INTERFACE -fprofile-generate -fprofile-update=atomic -fprofile-dir=${DEM_PGO_DIR})
  target_link_options(dem_options INTERFACE -fprofile-generate)
elseif(DEM_PGO STREQUAL "use")
  # Code the training did not run (the Gear integrator, the paper's Hertz law in 2D, ...) is
  # optimised as without PGO.
  target_compile_options(dem_options INTERFACE -fprofile-use -fprofile-dir=${DEM_PGO_DIR} -fprofile-partial-training
                                               -Wno-missing-profile)
  target_compile_definitions(dem_options INTERFACE DEM_PGO_USE=1)
elseif(NOT DEM_PGO STREQUAL "")
  message(FATAL_ERROR "DEM_PGO must be empty, generate or use, got '${DEM_PGO}'")
endif()
target_include_directories(dem_options INTERFACE ${PROJECT_SOURCE_DIR})

add_subdirectory(soa)
add_subdirectory(integrators)
add_subdirectory(kernel)
add_subdirectory(io)
add_subdirectory(scenes)
add_subdirectory(tools)
if(DEM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DEM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
