# site_trainer train (owner: model): the trainer in-process and the real executable, on clips
# of the synthetic generator written to a TempDir.
sb_add_test(test_site_train SOURCES ${CMAKE_CURRENT_LIST_DIR}/train_test.cpp LIBS sb_site
            LABELS integration site model DEPENDS site_trainer synth_motion)
# The position loss's forward kinematics (owner: model): against the motion library's FK.
set(_sb_body_tests ${CMAKE_CURRENT_LIST_DIR}/body_positions_test.cpp
                   ${PROJECT_SOURCE_DIR}/tests/common/motion/procedural.cpp)
sb_add_test(test_site_body_positions SOURCES ${_sb_body_tests} LIBS sb_site LABELS unit site model)
