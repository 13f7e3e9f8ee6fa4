# The coordinator's commands called in process (run_x + print; serve in a thread on 127.0.0.1),
# and the shared transfer flags.
set(_sb_cmd_dir ${CMAKE_CURRENT_LIST_DIR}/commands)
sb_add_test(test_coordinator_commands
            SOURCES ${_sb_cmd_dir}/store_commands_test.cpp ${_sb_cmd_dir}/transfer_commands_test.cpp
                    ${_sb_cmd_dir}/daemon_commands_test.cpp
                    ${_sb_cmd_dir}/transfer_limits_test.cpp ${_sb_cmd_dir}/security_table_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/transfer/model_fixture.cpp
            LIBS sb_coord_commands LABELS unit coordinator DEPENDS synth_motion)
set_source_files_properties(${_sb_cmd_dir}/store_commands_test.cpp
                            ${_sb_cmd_dir}/daemon_commands_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
