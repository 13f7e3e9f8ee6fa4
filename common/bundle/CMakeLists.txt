# Bundles: signatures (federation) and the weights file (model). Nothing here uses LibTorch
# except safetensors_torch.cpp (tensor conversion of the torch-free safetensors parser).
set(_sb_bundle_federation_sources bundle_check.cpp ed25519.cpp)
target_sources(sb_common PRIVATE ${_sb_bundle_federation_sources})
set_source_files_properties(${_sb_bundle_federation_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)

set(_sb_bundle_model_sources safetensors.cpp)
target_sources(sb_common PRIVATE ${_sb_bundle_model_sources} safetensors_torch.cpp)
set_source_files_properties(${_sb_bundle_model_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
