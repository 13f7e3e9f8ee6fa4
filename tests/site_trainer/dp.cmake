# DP-SGD (owner: privacy): per-unit gradients against a per-example loop, clipping, the DP
# trainer's resume and budget, the standardization statistics under DP, on a tiny model and
# synthetic clips.
sb_add_test(test_site_dp
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/dp_test.cpp ${CMAKE_CURRENT_LIST_DIR}/dp_statistics_test.cpp
            LIBS sb_site
            LABELS integration site privacy DEPENDS site_trainer synth_motion)
