find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(ZLIB REQUIRED)

# The chute driver's parts (scenes, configuration, measurements, checkpoints, outputs), one job
# per file; every .cpp here but the command's main belongs to the library the tests link.
file(GLOB DEM_CHUTE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER DEM_CHUTE_SOURCES EXCLUDE REGEX "chute_main\\.cpp$")
add_library(dem_chute STATIC ${DEM_CHUTE_SOURCES})
add_library(dem::chute ALIAS dem_chute)
target_link_libraries(dem_chute PUBLIC dem::io dem::scenes tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json ZLIB::ZLIB)

# The commit each run's metadata.json and `chute --version` name: the source tree's at the build.
target_link_libraries(dem_chute PRIVATE dem::git_info)
set_source_files_properties(run_outputs.cpp PROPERTIES COMPILE_DEFINITIONS "DEM_VERSION=\"${PROJECT_VERSION}\"")
# `chute --version`: the commit and how this binary was built.
string(TOUPPER "${CMAKE_BUILD_TYPE}" DEM_BUILD_TYPE_UPPER)
string(STRIP "${CMAKE_BUILD_TYPE} (${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}: ${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${DEM_BUILD_TYPE_UPPER}}), DEM_OPENMP=${DEM_OPENMP} DEM_NATIVE=${DEM_NATIVE} DEM_SANITIZE=${DEM_SANITIZE}" DEM_BUILD_FLAGS)
set_source_files_properties(chute_main.cpp PROPERTIES COMPILE_DEFINITIONS
                            "DEM_VERSION=\"${PROJECT_VERSION}\";DEM_BUILD_FLAGS=\"${DEM_BUILD_FLAGS}\"")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/chute_main.cpp)
  add_executable(chute chute_main.cpp)
  target_link_libraries(chute PRIVATE dem::chute CLI11::CLI11)
  target_link_libraries(chute PRIVATE dem::git_info)
endif()
