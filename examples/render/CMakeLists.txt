# sb_render: a small raster (anti-aliased lines, discs, a built-in 5x7 font), PNG through
# libpng, and the motion pictures (stick-figure strips, root paths). No LibTorch.
add_library(sb_render STATIC canvas.cpp figure.cpp font.cpp)
target_link_libraries(sb_render PUBLIC sb_motion PNG::PNG)
sb_expose_headers(sb_render examples/render)
sb_set_warnings(sb_render)

add_executable(render main.cpp)
target_link_libraries(render PRIVATE sb_render sb_viewer)
sb_set_warnings(render)
