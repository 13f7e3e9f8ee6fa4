# The coordinator's privacy policy (owner: privacy): bundles over max_epsilon or
# without DP where require_dp is set are refused and logged, over the real server.
sb_add_test(test_coordinator_privacy
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/privacy/publish_policy_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/server_fixture.cpp
            LIBS sb_coord_commands LABELS coordinator federation privacy DEPENDS coordinator)
