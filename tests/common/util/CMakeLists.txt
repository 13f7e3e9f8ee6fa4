sb_add_test(test_util SOURCES clock_test.cpp json_test.cpp status_test.cpp fs_test.cpp cli_test.cpp digest_test.cpp progress_test.cpp
            names_test.cpp
            heap_test.cpp LIBS sb_util TORCH_FREE LABELS unit util)
set_source_files_properties(clock_test.cpp json_test.cpp status_test.cpp fs_test.cpp cli_test.cpp digest_test.cpp progress_test.cpp
                            names_test.cpp
                            heap_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
