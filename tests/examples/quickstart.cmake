# examples/quickstart.sh --quick end to end: three clinics, a coordinator on 127.0.0.1, a client,
# the evaluation harness, pictures and the audit report (the README's main job, shortened).
sb_add_test(test_quickstart
            SOURCES ${CMAKE_CURRENT_LIST_DIR}/quickstart_test.cpp
            LABELS e2e examples
            DEPENDS site_trainer coordinator synth_motion render evaluate)
