# One suite per test_*.cpp here, each linked against the chute driver's library. A suite whose
# name ends in _physics is a long run, left to `ctest -L physics` (tools/physics_tests.sh).
file(GLOB DEM_CHUTE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${DEM_CHUTE_TESTS})
  get_filename_component(name ${source} NAME_WE)
  set(label chute)
  if(name MATCHES "_physics$")
    set(label physics)
  endif()
  dem_add_suite(${name} ${label} ${source})
  target_link_libraries(${name} PRIVATE dem::chute)
  target_compile_definitions(${name} PRIVATE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()

# The command line itself: bad input names the problem; export writes a LAMMPS scene.
if(TARGET chute)
  add_test(NAME chute_cli_unknown_key COMMAND chute config --set run.tlit=24)
  set_tests_properties(chute_cli_unknown_key PROPERTIES LABELS chute
                       PASS_REGULAR_EXPRESSION "run\\.tlit is not a known key of \\[run\\]")
  add_test(NAME chute_cli_bad_value COMMAND chute config ${PROJECT_SOURCE_DIR}/examples/quickstart.toml --set run.tilt=95)
  set_tests_properties(chute_cli_bad_value PROPERTIES LABELS chute PASS_REGULAR_EXPRESSION "run\\.tilt must be in \\[0, 90\\) degrees, got 95")
  add_test(NAME chute_cli_missing_config COMMAND chute run no-such-config.toml)
  set_tests_properties(chute_cli_missing_config PROPERTIES LABELS chute PASS_REGULAR_EXPRESSION "no-such-config\\.toml")
  add_test(NAME chute_cli_bad_checkpoint COMMAND chute resume ${PROJECT_SOURCE_DIR}/examples/quickstart.toml)
  set_tests_properties(chute_cli_bad_checkpoint PROPERTIES LABELS chute PASS_REGULAR_EXPRESSION "checkpoint .*quickstart\\.toml: ")
  add_test(NAME chute_cli_export COMMAND chute export ${PROJECT_SOURCE_DIR}/examples/quickstart.toml
                                         --to ${CMAKE_CURRENT_BINARY_DIR}/cli-export --steps 100)
  set_tests_properties(chute_cli_export PROPERTIES LABELS chute PASS_REGULAR_EXPRESSION "wrote .*data\\.scene")
endif()

# The command line as a user meets it (exit codes, signals, hostile files, dumps LAMMPS reads back).
if(TARGET chute AND TARGET dem_lammps_run)
  add_test(NAME chute_cli_py COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_chute_cli.py
                                     $<TARGET_FILE:chute> $<TARGET_FILE:dem_lammps_run> ${PROJECT_SOURCE_DIR})
  set_tests_properties(chute_cli_py PROPERTIES LABELS chute TIMEOUT 300)
endif()

# bench/side_by_side.py on the paper's scenes, a few steps, checks only (skipped without lmp).
if(TARGET chute AND TARGET dem_lammps_run)
  add_test(NAME side_by_side_paper_py COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_side_by_side_paper.py
                                              $<TARGET_FILE:chute> $<TARGET_FILE:dem_lammps_run> ${PROJECT_SOURCE_DIR})
  set_tests_properties(side_by_side_paper_py PROPERTIES LABELS chute TIMEOUT 300)
endif()

# The study's analysis (tools/chute_analysis.py): Mohr-circle gap angle, fits, profile reader, bulk.
add_test(NAME chute_analysis_py COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/chute/test_chute_analysis.py)
set_tests_properties(chute_analysis_py PROPERTIES LABELS chute)
