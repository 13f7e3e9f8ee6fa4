sb_add_fuzzer(fuzz_audit SOURCES ${CMAKE_CURRENT_LIST_DIR}/audit_fuzz.cpp LIBS sb_audit)
