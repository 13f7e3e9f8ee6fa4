# The site_trainer commands called in process (run_x and print): keygen, train and sample on a
# tiny model, publish and audit refusals, inspect's missing directory.
set(_sb_site_cmd_tests ${CMAKE_CURRENT_LIST_DIR}/commands_test.cpp
                       ${PROJECT_SOURCE_DIR}/tests/common/motion/procedural.cpp)
sb_add_test(test_site_commands SOURCES ${_sb_site_cmd_tests} LIBS sb_site LABELS unit site)
set_source_files_properties(${PROJECT_SOURCE_DIR}/tests/common/motion/procedural.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
