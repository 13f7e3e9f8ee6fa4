sb_add_test(test_diffusion SOURCES schedule_test.cpp LABELS unit diffusion)
sb_add_test(test_diffusion_sampling
            SOURCES keyframes_test.cpp ddim_test.cpp kmcg_test.cpp windows_test.cpp
                    test_denoisers.cpp
            LABELS unit diffusion)
set_source_files_properties(keyframes_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
sb_add_test(test_bridge SOURCES bridge_test.cpp bridge_fixture.cpp LABELS unit diffusion)
sb_add_test(test_batched_steps SOURCES batched_steps_test.cpp bridge_fixture.cpp
            LABELS unit diffusion)
