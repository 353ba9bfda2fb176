# Files in and out: the one atomic-file writer (every output of the project goes through it),
# LAMMPS data files and dumps, periodic replication of a scene, and the memory check that refuses
# a particle count before it is allocated.
add_library(dem_io STATIC atomic_file.cpp lammps_data.cpp)
add_library(dem::io ALIAS dem_io)
target_link_libraries(dem_io PUBLIC dem::kernel)
