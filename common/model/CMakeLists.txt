# The denoiser (LibTorch), its torch-free architecture description and manifest (both parse
# peer bytes at the coordinator and build in the fuzz build), and the model directory.
set(_sb_model_torch_free_sources
    config.cpp
    manifest.cpp)
target_sources(sb_common PRIVATE ${_sb_model_torch_free_sources}
    attention.cpp
    capture.cpp
    denoiser.cpp
    model_dir.cpp)
set_source_files_properties(${_sb_model_torch_free_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
# Attention calls the BLAS GEMM itself (attention.h: LibTorch's CPU bmm is 30x slower here),
# from libblas.so.3, the library LibTorch links (OpenBLAS through Debian's alternatives). The
# runtime package provides that file: no BLAS -dev package (cblas.h, libblas.so) is needed.
find_library(SB_BLAS_LIBRARY NAMES libblas.so.3 REQUIRED)
target_link_libraries(sb_common PRIVATE ${SB_BLAS_LIBRARY})
