find_package(doctest REQUIRED)

add_library(dem_test_main OBJECT unit/main.cpp)
target_link_libraries(dem_test_main PUBLIC doctest::doctest)

# Each suite runs at 1 and 2 threads (OMP_NUM_THREADS), labelled for `ctest -L`.
function(dem_add_suite name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE dem::kernel dem_test_main doctest::doctest)
  foreach(threads 1 2)
    add_test(NAME ${name}_t${threads} COMMAND ${name})
    set_tests_properties(${name}_t${threads} PROPERTIES LABELS ${label} ENVIRONMENT OMP_NUM_THREADS=${threads})
  endforeach()
endfunction()

dem_add_suite(test_contact_law unit unit/test_head_on_collision.cpp)
dem_add_suite(test_kernel_vs_brute_force unit unit/test_kernel_vs_brute_force.cpp)
dem_add_suite(test_flow_frame unit unit/test_flow_frame.cpp)
dem_add_suite(test_flow_profile_fit unit unit/test_flow_profile_fit.cpp)
target_link_libraries(test_flow_profile_fit PRIVATE Eigen3::Eigen)
dem_add_suite(test_energy_conservation unit unit/test_energy_conservation.cpp)
dem_add_suite(test_friction unit unit/test_friction.cpp)
dem_add_suite(test_hertz_law unit unit/test_hertz_law.cpp)
dem_add_suite(test_momentum unit unit/test_momentum.cpp)
dem_add_suite(test_validation unit unit/test_validation.cpp)
dem_add_suite(test_morton unit unit/test_morton.cpp)
dem_add_suite(test_cell_order unit unit/test_cell_order.cpp)
dem_add_suite(test_deferred_shares unit unit/test_deferred_shares.cpp)
dem_add_suite(test_integrators unit unit/test_integrators.cpp)
dem_add_suite(test_stability unit unit/test_stability.cpp)
dem_add_suite(test_lanes unit unit/test_lanes.cpp)
add_subdirectory(regression)
add_subdirectory(chute)

# The regression verdict and bench/regress.py's rounds (bench/verdict.py) on stand-in data.
add_test(NAME bench_tools_py COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/bench/test_ab_benchmarks.py)
set_tests_properties(bench_tools_py PROPERTIES LABELS unit)

# The folders include one way (docs/architecture.md).
add_test(NAME layers COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/check_layers.py)
set_tests_properties(layers PROPERTIES LABELS unit)

# No function body in kernel/, integrators/ or soa/ over 80 lines (docs/architecture.md), and the
# checker itself on sources of known function lengths.
add_test(NAME function_length COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/check_function_length.py)
add_test(NAME function_length_py COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/tools/test_check_function_length.py)
set_tests_properties(function_length function_length_py PROPERTIES LABELS unit)
