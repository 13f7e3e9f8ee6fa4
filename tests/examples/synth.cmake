# Tests of the synthetic walking generator (examples/synth_motion): library and program.
sb_add_test(test_synth SOURCES synth_test.cpp LIBS sb_synth LABELS examples synth
            DEPENDS synth_motion synth_stats)
set_source_files_properties(synth_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
