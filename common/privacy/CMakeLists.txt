# The privacy accountant: plain C++ (no LibTorch), so the coordinator and the fuzz build can use it.
sb_add_library(sb_privacy SOURCES rdp.cpp PUBLIC sb_util)
