sb_add_test(test_diffusion SOURCES schedule_test.cpp LABELS unit diffusion)
