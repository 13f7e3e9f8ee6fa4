sb_add_fuzzer(fuzz_mdp SOURCES ${CMAKE_CURRENT_LIST_DIR}/mdp_fuzz.cpp LIBS sb_net)
