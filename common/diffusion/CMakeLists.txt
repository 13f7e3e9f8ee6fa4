# Noise schedule, DDIM, windows, the bridge, KMCG and the transfer (LibTorch).
if(SB_FUZZ)
    return()
endif()
sb_add_library(sb_diffusion
    SOURCES batched_bench.cpp batched_steps.cpp bridge.cpp ddim.cpp keyframes.cpp kmcg.cpp
            schedule.cpp transfer.cpp transfer_bench.cpp windows.cpp
    PUBLIC sb_model sb_motion TORCH)
# keyframes.cpp is plain C++ (no LibTorch): skip the precompiled header.
set_source_files_properties(keyframes.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
