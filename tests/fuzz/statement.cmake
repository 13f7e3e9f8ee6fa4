sb_add_fuzzer(fuzz_statement SOURCES ${CMAKE_CURRENT_LIST_DIR}/statement_fuzz.cpp LIBS sb_net)
