# Velocity Verlet and Gear3 as policy types of the step (integrator.hpp); header-only, on top of
# soa/, kernel/primitives/ and kernel/models/ (tools/check_layers.py).
add_library(dem_integrators INTERFACE)
add_library(dem::integrators ALIAS dem_integrators)
target_link_libraries(dem_integrators INTERFACE dem::soa)
