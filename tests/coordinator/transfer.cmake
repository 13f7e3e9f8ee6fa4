# coordinator transfer (local store): the real executable on real BVH and model directories.
sb_add_test(test_coordinator_transfer
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/transfer/transfer_command_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/transfer/model_fixture.cpp
            LABELS integration coordinator
            DEPENDS coordinator synth_motion)
