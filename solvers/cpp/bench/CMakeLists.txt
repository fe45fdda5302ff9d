add_executable(flipcore_bench bench_main.cpp)
target_link_libraries(flipcore_bench PRIVATE flipcore)
target_compile_options(flipcore_bench PRIVATE -Wall -Wextra)
# The commit at configure time ("-dirty" with uncommitted changes), for --json;
# -DFLIPBENCH_COMMIT_ID=... names it for a source tree without git metadata.
set(FLIPBENCH_COMMIT_ID "" CACHE STRING "commit recorded in flipcore_bench --json (default: git describe)")
set(FLIPBENCH_GIT_COMMIT "${FLIPBENCH_COMMIT_ID}")
if(NOT FLIPBENCH_GIT_COMMIT)
  execute_process(COMMAND git describe --always --dirty --abbrev=40 --exclude=*
                WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" OUTPUT_VARIABLE FLIPBENCH_GIT_COMMIT
                OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
endif()
if(FLIPBENCH_GIT_COMMIT)
  target_compile_definitions(flipcore_bench PRIVATE FLIPBENCH_COMMIT="${FLIPBENCH_GIT_COMMIT}")
endif()
