target_sources(sb_common PRIVATE
    frechet.cpp
    motion_metrics.cpp)
# Plain C++ in double precision, no LibTorch: skip the precompiled header.
set_source_files_properties(frechet.cpp motion_metrics.cpp TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
