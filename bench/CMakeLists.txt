find_package(benchmark REQUIRED)

# Test only: every timed iteration made this many per cent longer (support/slowdown.hpp), to show
# that bench/regress.sh reports a slower build. 0 (the default) leaves the benchmarks untouched.
set(DEM_BENCH_SLOWDOWN 0 CACHE STRING "Test only: per cent added to every benchmark iteration by a busy wait")

# What every result's context block records (support/bench_main.cpp): the compiler and flags,
# fixed at configure time, and the commit, refreshed at every build.
get_target_property(dem_option_flags dem_options INTERFACE_COMPILE_OPTIONS)
string(TOUPPER "${CMAKE_BUILD_TYPE}" build_type_upper)
string(JOIN " " DEM_BENCH_FLAGS ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${build_type_upper}} ${dem_option_flags})
string(REPLACE "\"" "\\\"" DEM_BENCH_FLAGS "${DEM_BENCH_FLAGS}")
configure_file(support/bench_build_info.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/bench_build_info.hpp @ONLY)
add_library(dem_bench_main STATIC support/bench_main.cpp)
target_include_directories(dem_bench_main PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(dem_bench_main PRIVATE dem::git_info)
target_compile_definitions(dem_bench_main PUBLIC DEM_BENCH_SLOWDOWN=${DEM_BENCH_SLOWDOWN})
target_link_libraries(dem_bench_main PUBLIC benchmark::benchmark PRIVATE dem::options)

add_executable(bench_stages bench_stages.cpp)
target_link_libraries(bench_stages PRIVATE dem::scenes dem_bench_main)
add_executable(bench_chute bench_chute.cpp)
target_link_libraries(bench_chute PRIVATE dem::io dem_bench_main)
# 2 threads against 1 on data.chute, alternated in one process so a drifting host cancels out.
if(DEM_OPENMP)
  add_executable(thread_scaling thread_scaling.cpp)
  target_link_libraries(thread_scaling PRIVATE dem::io)
endif()
# Accuracy against cost of the integrators (docs/accuracy.md; plot with bench/work_precision.py).
add_executable(work_precision work_precision.cpp)
target_link_libraries(work_precision PRIVATE dem::scenes)
# The force loop's eight-lane column read: gather instruction against scalar loads.
add_executable(bench_gather bench_gather.cpp)
target_link_libraries(bench_gather PRIVATE dem::kernel dem_bench_main)
# The core's clock after bursts of vector work of each width (why the SIMD kernel runs slower
# clocks than scalar code on some Intel cores).
add_executable(bench_clock bench_clock.cpp)
target_link_libraries(bench_clock PRIVATE dem::kernel dem_bench_main)
