# Bundles: signatures (federation) and the weights file (model). Nothing here uses LibTorch.
set(_sb_bundle_federation_sources ed25519.cpp)
target_sources(sb_common PRIVATE ${_sb_bundle_federation_sources})
set_source_files_properties(${_sb_bundle_federation_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
