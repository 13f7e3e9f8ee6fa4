# File formats below the model: the safetensors weights file. The parser (sb_io) is torch-free,
# since the coordinator and the fuzzers read peer bytes with it; sb_io_torch converts to tensors.
sb_add_library(sb_io SOURCES safetensors.cpp HEADERS safetensors.h PUBLIC sb_util)
if(NOT SB_FUZZ)
    sb_add_library(sb_io_torch SOURCES safetensors_torch.cpp HEADERS safetensors_torch.h
                   PUBLIC sb_io TORCH)
endif()
