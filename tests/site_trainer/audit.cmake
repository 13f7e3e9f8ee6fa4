# site_trainer audit (owner: privacy): memorization audit of tiny models trained by the real
# executable on synthetic clips, its refusals, and the summary publish attaches.
sb_add_test(test_site_audit SOURCES ${CMAKE_CURRENT_LIST_DIR}/audit_test.cpp LIBS sb_site
            LABELS integration site privacy DEPENDS site_trainer synth_motion)
