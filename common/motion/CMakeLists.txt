# sb::motion: BVH, skeleton, rotations, features, clips. Plain C++ (no LibTorch), so the fuzz
# build links it too.
sb_add_library(sb_motion
    SOURCES bvh.cpp dataset.cpp features.cpp joint_names.cpp mirror.cpp motion.cpp rotation.cpp
            skeleton.cpp
    PUBLIC sb_util)
