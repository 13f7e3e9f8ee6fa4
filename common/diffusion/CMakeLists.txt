# Noise schedule (model role); DDIM, the bridge and KMCG (transfer role).
target_sources(sb_common PRIVATE
    bridge.cpp
    ddim.cpp
    keyframes.cpp
    kmcg.cpp
    schedule.cpp
    transfer.cpp
    transfer_bench.cpp
    windows.cpp)
# keyframes.cpp is plain C++ (no LibTorch): skip the precompiled header.
set_source_files_properties(keyframes.cpp TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
