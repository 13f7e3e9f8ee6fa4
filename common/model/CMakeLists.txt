# The model: its torch-free description (sb_model_spec: architecture config and manifest, which
# parse peer bytes at the coordinator and build in the fuzz build) and the denoiser with its
# model directory (sb_model, LibTorch).
sb_add_library(sb_model_spec SOURCES config.cpp manifest.cpp noise_levels.cpp
               HEADERS config.h manifest.h noise_levels.h
               PUBLIC sb_io sb_motion)
if(SB_FUZZ)
    return()
endif()
sb_add_library(sb_model SOURCES attention.cpp capture.cpp denoiser.cpp model_dir.cpp
               HEADERS attention.h capture.h denoiser.h model_dir.h
               PUBLIC sb_model_spec sb_io_torch TORCH)
# Attention calls the BLAS GEMM itself (attention.h: LibTorch's CPU bmm is 30x slower here),
# from libblas.so.3, the library LibTorch links (OpenBLAS through Debian's alternatives). The
# runtime package provides that file: no BLAS -dev package (cblas.h, libblas.so) is needed.
find_library(SB_BLAS_LIBRARY NAMES libblas.so.3 REQUIRED)
target_link_libraries(sb_model PRIVATE ${SB_BLAS_LIBRARY})
