# sb_synth: the synthetic styled-locomotion generator (gait.h) and the style statistics
# (style_stats.h) that tests, the quickstart and the model engineers use to judge samples.
# Plain C++ over common/motion: no LibTorch, so no precompiled header.
add_library(sb_synth STATIC gait.cpp styles.cpp style_stats.cpp)
target_link_libraries(sb_synth PUBLIC sb_motion)
sb_expose_headers(sb_synth examples/synth_motion)
sb_set_warnings(sb_synth)

add_executable(synth_motion main.cpp)
target_link_libraries(synth_motion PRIVATE sb_synth spdlog::spdlog)
sb_set_warnings(synth_motion)

add_executable(synth_stats stats_main.cpp)
target_link_libraries(synth_stats PRIVATE sb_synth)
sb_set_warnings(synth_stats)

