add_library(dem_soa INTERFACE)
add_library(dem::soa ALIAS dem_soa)
target_link_libraries(dem_soa INTERFACE dem::options)
