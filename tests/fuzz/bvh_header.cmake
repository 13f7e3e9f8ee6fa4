# The BVH header reader and the checks made from it before a parse (owner: motion): any bytes
# must give a header within the reader's bounds or the parser's own error, never a crash, a hang
# or an allocation beyond what the bounds allow (.ci/fuzz runs it with a lower RSS and malloc
# limit than the other harnesses).
sb_add_fuzzer(fuzz_bvh_header SOURCES ${CMAKE_CURRENT_LIST_DIR}/bvh_header_fuzz.cpp LIBS sb_motion)
