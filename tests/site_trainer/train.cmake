# site_trainer train (owner: model): the trainer in-process and the real executable, on clips
# of the synthetic generator written to a TempDir.
sb_add_test(test_site_train SOURCES ${CMAKE_CURRENT_LIST_DIR}/train_test.cpp LIBS sb_site
            LABELS integration site model DEPENDS site_trainer synth_motion)
