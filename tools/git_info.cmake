# Run at every build (cmake -P): writes OUTPUT with the source tree's commit and whether tracked
# files differ from it, rewriting the file only when that changed (so nothing rebuilds otherwise).
# The benchmarks' context and the chute driver's metadata.json and --version read it, so a binary
# names the commit it was built from, not the one of the last configure.
#   cmake -DSOURCE_DIR=... -DOUTPUT=... -P git_info.cmake
execute_process(COMMAND git rev-parse HEAD WORKING_DIRECTORY "${SOURCE_DIR}"
                OUTPUT_VARIABLE commit OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE commit_status ERROR_QUIET)
if(NOT commit_status EQUAL 0)
  set(commit "unknown")
endif()
execute_process(COMMAND git --no-optional-locks status --porcelain --untracked-files=no WORKING_DIRECTORY "${SOURCE_DIR}"
                OUTPUT_VARIABLE changes RESULT_VARIABLE status_status ERROR_QUIET)
if(NOT commit_status EQUAL 0 OR (status_status EQUAL 0 AND changes STREQUAL ""))
  set(dirty 0)  # a clean tree, or no git to tell: "unknown" says the rest
else()
  set(dirty 1)
endif()
file(WRITE "${OUTPUT}.tmp" "#pragma once\n#define DEM_GIT_COMMIT \"${commit}\"\n#define DEM_GIT_DIRTY ${dirty}\n")
configure_file("${OUTPUT}.tmp" "${OUTPUT}" COPYONLY)
file(REMOVE "${OUTPUT}.tmp")
