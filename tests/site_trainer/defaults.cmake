# The defaults that train's and pretrain's help and docs/training.md state, against the code's.
sb_add_test(test_site_defaults SOURCES ${CMAKE_CURRENT_LIST_DIR}/defaults_test.cpp LIBS sb_site
            LABELS unit site docs)
