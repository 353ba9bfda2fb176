find_package(CLI11 REQUIRED)

# Runs a LAMMPS data file with the parameters of in.hooke (see bench/side_by_side.py).
add_executable(dem_lammps_run lammps_run.cpp)
target_link_libraries(dem_lammps_run PRIVATE dem::io CLI11::CLI11)

add_subdirectory(chute)
