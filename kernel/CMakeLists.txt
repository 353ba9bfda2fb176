# The kernel: primitives/ (box, thread ranges, body force, flow frame, displacement) and models/
# (the contact laws) below the integrators; the pair table, its chunk plan, neighbour list, force
# stage and the step above them. Simulation<2> and Simulation<3> are compiled here once.
add_library(dem_kernel STATIC
  cell_grid.cpp
  chunk_plan.cpp
  contact_table.cpp
  guards.cpp
  neighbor_list.cpp
  simulation.cpp
  models/contact_model.cpp)
add_library(dem::kernel ALIAS dem_kernel)
target_link_libraries(dem_kernel PUBLIC dem::soa dem::integrators)
