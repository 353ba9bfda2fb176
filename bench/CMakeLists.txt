find_package(benchmark REQUIRED)
add_executable(bench_stages bench_stages.cpp)
target_link_libraries(bench_stages PRIVATE dem::kernel benchmark::benchmark)
add_executable(bench_chute bench_chute.cpp)
target_link_libraries(bench_chute PRIVATE dem::tools benchmark::benchmark)
# Accuracy against cost of the integrators (docs/accuracy.md; plot with bench/work_precision.py).
add_executable(work_precision work_precision.cpp)
target_link_libraries(work_precision PRIVATE dem::kernel)
# The force loop's eight-lane column read: gather instruction against scalar loads.
add_executable(bench_gather bench_gather.cpp)
target_link_libraries(bench_gather PRIVATE dem::kernel benchmark::benchmark)
# The core's clock after bursts of vector work of each width (why the SIMD kernel runs slower
# clocks than scalar code on some Intel cores).
add_executable(bench_clock bench_clock.cpp)
target_link_libraries(bench_clock PRIVATE dem::kernel benchmark::benchmark)
