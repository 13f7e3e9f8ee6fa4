# site_trainer inspect (owner: motion): runs the real executable on BVH files in a TempDir.
set(_sb_inspect_tests ${CMAKE_CURRENT_LIST_DIR}/inspect_test.cpp
                      ${PROJECT_SOURCE_DIR}/tests/common/motion/procedural.cpp)
sb_add_test(test_site_inspect SOURCES ${_sb_inspect_tests} LABELS integration site motion
            DEPENDS site_trainer synth_motion)
set_source_files_properties(${_sb_inspect_tests} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
# The same command called in process (run_inspect and print).
set(_sb_inspect_run_tests ${CMAKE_CURRENT_LIST_DIR}/inspect_run_test.cpp
                          ${PROJECT_SOURCE_DIR}/tests/common/motion/procedural.cpp)
sb_add_test(test_site_inspect_run SOURCES ${_sb_inspect_run_tests} LIBS sb_site
            LABELS unit site motion)
set_source_files_properties(${CMAKE_CURRENT_LIST_DIR}/inspect_run_test.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
