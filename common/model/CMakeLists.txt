# The denoiser (LibTorch), its torch-free architecture description and manifest (both parse
# peer bytes at the coordinator and build in the fuzz build), and the model directory.
set(_sb_model_torch_free_sources
    config.cpp
    manifest.cpp)
target_sources(sb_common PRIVATE ${_sb_model_torch_free_sources}
    cached_denoiser.cpp
    denoiser.cpp
    model_dir.cpp)
set_source_files_properties(${_sb_model_torch_free_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
