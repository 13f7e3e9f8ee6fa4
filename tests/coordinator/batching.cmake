# Step batching of concurrent transfers in the coordinator's TransferService and its
# coordinator.json keys.
sb_add_test(test_coordinator_batching
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/batching/batched_service_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/walk_models.cpp
                    ${PROJECT_SOURCE_DIR}/tests/common/diffusion/bridge_fixture.cpp
            LIBS sb_coord_server LABELS coordinator batching)
