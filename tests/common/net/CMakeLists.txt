set(_sb_net_test_sources identity_test.cpp mdp_test.cpp protocol_test.cpp statements_test.cpp
                          transport_test.cpp)
sb_add_test(test_net SOURCES ${_sb_net_test_sources} LIBS sb_net TORCH_FREE LABELS unit net)
set_source_files_properties(${_sb_net_test_sources} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
