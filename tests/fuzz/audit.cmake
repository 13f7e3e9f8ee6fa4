sb_add_fuzzer(fuzz_audit SOURCES ${CMAKE_CURRENT_LIST_DIR}/audit_fuzz.cpp
              ${PROJECT_SOURCE_DIR}/common/audit/audit_log.cpp)
