find_package(CLI11 REQUIRED)

# The source tree's commit in dem_git_info.hpp (DEM_GIT_COMMIT, DEM_GIT_DIRTY), which every build
# rewrites when the commit or the tree's cleanness changed (git_info.cmake): the chute driver's
# metadata.json and --version and the benchmarks' context name it. Link dem::git_info to read it.
set(DEM_GIT_INFO_DIR ${CMAKE_CURRENT_BINARY_DIR}/git_info)
add_custom_target(dem_git_info_header
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${DEM_GIT_INFO_DIR}/dem_git_info.hpp
          -P ${CMAKE_CURRENT_SOURCE_DIR}/git_info.cmake
  BYPRODUCTS ${DEM_GIT_INFO_DIR}/dem_git_info.hpp)
add_library(dem_git_info INTERFACE)
target_include_directories(dem_git_info INTERFACE ${DEM_GIT_INFO_DIR})
add_dependencies(dem_git_info dem_git_info_header)
add_library(dem::git_info ALIAS dem_git_info)

# Runs a LAMMPS data file with the parameters of in.hooke (see bench/side_by_side.py).
add_executable(dem_lammps_run lammps_run.cpp)
target_link_libraries(dem_lammps_run PRIVATE dem::io CLI11::CLI11)

add_subdirectory(chute)
