# Federation (issue 5): the coordinator's server, registry, uploads and audit over real sockets.
set(_sb_fed_dir ${CMAKE_CURRENT_LIST_DIR}/federation)
set(_sb_fed_sources ${_sb_fed_dir}/server_fixture.cpp ${_sb_fed_dir}/server_test.cpp
    ${_sb_fed_dir}/registry_test.cpp ${_sb_fed_dir}/cli_test.cpp)
set(_sb_fed_torch_sources ${_sb_fed_dir}/publish_test.cpp)
sb_add_test(test_federation SOURCES ${_sb_fed_sources} ${_sb_fed_torch_sources} LIBS sb_coordinator
            LABELS coordinator federation DEPENDS coordinator site_trainer)
set_source_files_properties(${_sb_fed_sources} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
