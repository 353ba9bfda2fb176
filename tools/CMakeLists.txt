find_package(CLI11 REQUIRED)

# Scenes, I/O and drivers shared by tests, benchmarks and the command-line tools. The one
# atomic-file writer (kept in chute/ for now) serves the dumps here and the chute driver's files.
add_library(dem_tools STATIC lammps_data.cpp chute/atomic_file.cpp)
add_library(dem::tools ALIAS dem_tools)
target_link_libraries(dem_tools PUBLIC dem::kernel)

# Runs a LAMMPS data file with the parameters of in.hooke (see bench/side_by_side.py).
add_executable(dem_lammps_run lammps_run.cpp)
target_link_libraries(dem_lammps_run PRIVATE dem::tools CLI11::CLI11)

add_subdirectory(chute)
