# The privacy accountant and the membership statistics of the audit: plain C++ (no LibTorch), so
# the coordinator and the fuzz build can use them.
sb_add_library(sb_privacy SOURCES rdp.cpp membership.cpp PUBLIC sb_util)
