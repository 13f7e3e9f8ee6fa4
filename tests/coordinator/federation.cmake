# Federation: the coordinator's server, registry, uploads and audit over real sockets.
set(_sb_fed_dir ${CMAKE_CURRENT_LIST_DIR}/federation)
set(_sb_fed_sources ${_sb_fed_dir}/server_fixture.cpp ${_sb_fed_dir}/server_test.cpp
    ${_sb_fed_dir}/registry_test.cpp ${_sb_fed_dir}/cli_test.cpp)
set(_sb_fed_torch_sources ${_sb_fed_dir}/publish_test.cpp)
# The end-to-end test runs `coordinator serve` and `site_trainer` as processes.
sb_add_test(test_federation_integration
            SOURCES ${_sb_fed_dir}/integration_test.cpp ${_sb_fed_dir}/process.cpp
                    ${_sb_fed_dir}/concurrency_test.cpp ${_sb_fed_dir}/server_fixture.cpp
                    ${_sb_fed_dir}/walk_models.cpp
                    ${PROJECT_SOURCE_DIR}/tests/common/diffusion/bridge_fixture.cpp
            LIBS sb_coord_commands
            LABELS coordinator federation integration DEPENDS coordinator site_trainer)
sb_add_test(test_federation SOURCES ${_sb_fed_sources} ${_sb_fed_torch_sources} LIBS sb_coord_commands
            LABELS coordinator federation DEPENDS coordinator site_trainer)
set_source_files_properties(${_sb_fed_sources} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
