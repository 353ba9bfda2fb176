# Regression suites (label `regression`, run at 1 and 2 threads like the unit suites).
# Included from tests/CMakeLists.txt with add_subdirectory(regression), after dem_add_suite.
dem_add_suite(test_lammps_data regression test_lammps_data.cpp)
target_link_libraries(test_lammps_data PRIVATE dem::io)

dem_add_suite(test_data_chute regression test_data_chute.cpp)
target_link_libraries(test_data_chute PRIVATE dem::io)
target_compile_definitions(test_data_chute PRIVATE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

dem_add_suite(test_pinned_trajectories regression test_pinned_trajectories.cpp)
target_link_libraries(test_pinned_trajectories PRIVATE dem::chute)
target_compile_definitions(test_pinned_trajectories PRIVATE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
