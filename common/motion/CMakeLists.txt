# sb::motion: BVH, skeleton, rotations, features, clips. Plain C++ (no LibTorch), so these
# sources skip the precompiled torch header and the fuzz build can compile them.
set(_sb_motion_sources
    bvh.cpp
    dataset.cpp
    features.cpp
    motion.cpp
    rotation.cpp
    skeleton.cpp)
target_sources(sb_common PRIVATE ${_sb_motion_sources})
# TARGET_DIRECTORY: sb_common is defined in common/, and source properties are per directory.
set_source_files_properties(${_sb_motion_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
