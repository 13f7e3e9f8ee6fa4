sb_add_fuzzer(fuzz_protocol SOURCES ${CMAKE_CURRENT_LIST_DIR}/protocol_fuzz.cpp LIBS sb_net)
