# Coordinator security: publication rules without sockets, and the server under
# attack over real CURVE sockets on 127.0.0.1 (fail-closed audit, floods, bounds, withdrawal).
set(_sb_sec_dir ${CMAKE_CURRENT_LIST_DIR}/security)
sb_add_test(test_coordinator_publication SOURCES ${_sb_sec_dir}/publication_test.cpp
            LIBS sb_coord_store TORCH_FREE LABELS unit coordinator)
set_source_files_properties(${_sb_sec_dir}/publication_test.cpp
                            ${_sb_sec_dir}/connection_ledger_test.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
sb_add_test(test_coordinator_security
            SOURCES ${_sb_sec_dir}/server_security_test.cpp
                    ${_sb_sec_dir}/connection_ledger_test.cpp
                    ${_sb_sec_dir}/transfer_cost_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/server_fixture.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/walk_models.cpp
                    ${PROJECT_SOURCE_DIR}/tests/common/diffusion/bridge_fixture.cpp
            LIBS sb_coord_commands LABELS coordinator federation security DEPENDS coordinator)
# Rate limits and counted requests over real sockets, in-process (no LibTorch model needed).
sb_add_test(test_coordinator_request_bounds
            SOURCES ${_sb_sec_dir}/request_bounds_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/server_fixture.cpp
            LIBS sb_coord_server LABELS coordinator security TORCH_FREE)
# The publish-commit queue and the per-site quotas, with real signed bundles.
sb_add_test(test_coordinator_publish_bounds
            SOURCES ${_sb_sec_dir}/publish_bounds_test.cpp
                    ${CMAKE_CURRENT_LIST_DIR}/federation/server_fixture.cpp
            LIBS sb_coord_server LABELS coordinator security)
