# The denoiser (LibTorch), its torch-free architecture description and the model directory.
target_sources(sb_common PRIVATE
    config.cpp
    denoiser.cpp)
set_source_files_properties(config.cpp TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
