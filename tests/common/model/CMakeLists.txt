sb_add_test(test_model SOURCES attention_test.cpp config_test.cpp denoiser_test.cpp manifest_test.cpp
            style_test.cpp
            model_dir_test.cpp LABELS unit model)
set_source_files_properties(config_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
