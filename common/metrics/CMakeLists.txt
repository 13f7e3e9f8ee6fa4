# Motion metrics and the Frechet distance: plain C++ in double precision, no LibTorch.
sb_add_library(sb_metrics SOURCES frechet.cpp motion_metrics.cpp posture.cpp PUBLIC sb_util)
