add_library(dem_kernel STATIC
  cell_grid.cpp
  contact_table.cpp
  neighbor_list.cpp
  models/contact_model.cpp)
add_library(dem::kernel ALIAS dem_kernel)
target_link_libraries(dem_kernel PUBLIC dem::soa dem::integrators)
