find_package(benchmark REQUIRED)
add_executable(bench_stages bench_stages.cpp)
target_link_libraries(bench_stages PRIVATE dem::kernel benchmark::benchmark)
