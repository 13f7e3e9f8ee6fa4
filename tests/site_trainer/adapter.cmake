# Base models and site adapters (owner: model): pretrain, train --base, the adapter's per-unit
# DP gradients and resume, in process on clips of the synthetic generator.
sb_add_test(test_site_adapter SOURCES ${CMAKE_CURRENT_LIST_DIR}/adapter_test.cpp LIBS sb_site
            LABELS integration site model privacy DEPENDS synth_motion)
