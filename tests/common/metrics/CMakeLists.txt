set(_sb_metrics_tests frechet_test.cpp motion_metrics_test.cpp known_answer_test.cpp)
sb_add_test(test_metrics SOURCES ${_sb_metrics_tests} LIBS sb_metrics sb_motion TORCH_FREE
            LABELS unit metrics)
set_source_files_properties(${_sb_metrics_tests} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
