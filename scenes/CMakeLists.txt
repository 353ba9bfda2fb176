# Scenes shared by the tests, the benchmarks and the chute driver: jittered lattices, the
# two-particle collisions and their references, and the periodic random close packing the 3D
# chute base is cut from.
add_library(dem_scenes STATIC random_close_packing.cpp)
add_library(dem::scenes ALIAS dem_scenes)
target_link_libraries(dem_scenes PUBLIC dem::kernel)
