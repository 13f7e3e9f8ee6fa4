# site_trainer sample (owner: model): the real executable on a tiny model trained from clips of
# the synthetic generator in a TempDir.
sb_add_test(test_site_sample SOURCES ${CMAKE_CURRENT_LIST_DIR}/sample_test.cpp LIBS sb_common
            LABELS integration site model DEPENDS site_trainer synth_motion)
