# coordinator transfer --batch (bulk transfers): the manifest parser in process, and the real
# executable over a store, a manifest and 4 shards.
sb_add_test(test_coordinator_bulk_manifest
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/bulk/bulk_manifest_test.cpp
            LIBS sb_coord_commands
            LABELS unit coordinator)
# The shard that the kill and SIGTERM tests stop at a known row.
sb_add_test_program(sb_test_pausing_shard
                    SOURCES ${CMAKE_CURRENT_LIST_DIR}/bulk/pausing_shard_main.cpp
                    LIBS sb_coord_commands)
sb_add_test(test_coordinator_bulk
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/bulk/bulk_transfer_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/transfer/model_fixture.cpp
            LIBS sb_coord_store
            LABELS integration coordinator
            DEPENDS coordinator synth_motion sb_test_pausing_shard)
