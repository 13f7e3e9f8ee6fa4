set(_sb_motion_tests rotation_test.cpp bvh_test.cpp motion_test.cpp features_test.cpp dataset_test.cpp
                     real_like_test.cpp mirror_test.cpp joint_names_test.cpp procedural.cpp)
sb_add_test(test_motion SOURCES ${_sb_motion_tests} LIBS sb_motion TORCH_FREE LABELS unit motion)
set_source_files_properties(${_sb_motion_tests} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
