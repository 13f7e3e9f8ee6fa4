sb_add_test(test_model_store SOURCES ${CMAKE_CURRENT_LIST_DIR}/model_store_test.cpp
            LIBS sb_coord_store TORCH_FREE LABELS unit coordinator)
set_source_files_properties(${CMAKE_CURRENT_LIST_DIR}/model_store_test.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
