sb_add_test(test_metrics SOURCES frechet_test.cpp motion_metrics_test.cpp LIBS sb_metrics sb_motion TORCH_FREE
            LABELS unit metrics)
set_source_files_properties(frechet_test.cpp motion_metrics_test.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
