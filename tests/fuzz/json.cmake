sb_add_fuzzer(fuzz_json SOURCES ${CMAKE_CURRENT_LIST_DIR}/json_fuzz.cpp LIBS sb_util)
