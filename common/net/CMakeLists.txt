# Identities, the wire protocol and the ZeroMQ transport. Nothing here uses LibTorch.
set(_sb_net_sources identity.cpp protocol.cpp transport.cpp uploader.cpp)
target_sources(sb_common PRIVATE ${_sb_net_sources})
set_source_files_properties(${_sb_net_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
