sb_add_fuzzer(fuzz_expectation SOURCES ${CMAKE_CURRENT_LIST_DIR}/expectation_fuzz.cpp
              LIBS sb_coord_store)
