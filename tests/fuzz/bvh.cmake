# The BVH reader (owner: motion): any bytes must give a motion or a clear error, never a crash,
# a hang or unbounded memory; whatever it accepts must write and read back.
sb_add_fuzzer(fuzz_bvh SOURCES ${CMAKE_CURRENT_LIST_DIR}/bvh_fuzz.cpp LIBS sb_motion)
