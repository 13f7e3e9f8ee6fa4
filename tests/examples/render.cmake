# Tests of the renderer (examples/render): raster, PNG output, strips, paths, the program.
sb_add_test(test_render SOURCES render_test.cpp LIBS sb_render sb_synth PNG::PNG
            LABELS examples render DEPENDS render)
set_source_files_properties(render_test.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
