add_library(dem_integrators INTERFACE)
add_library(dem::integrators ALIAS dem_integrators)
target_link_libraries(dem_integrators INTERFACE dem::soa)
