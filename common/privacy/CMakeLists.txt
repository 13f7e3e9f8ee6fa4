# The privacy accountant: plain C++ (no LibTorch), so the coordinator and the fuzz build can use it.
target_sources(sb_common PRIVATE rdp.cpp)
set_source_files_properties(rdp.cpp TARGET_DIRECTORY sb_common PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
