sb_add_test(test_privacy SOURCES rdp_test.cpp membership_test.cpp LIBS sb_privacy TORCH_FREE
            LABELS unit privacy)
set_source_files_properties(rdp_test.cpp membership_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
