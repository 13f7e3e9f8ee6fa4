set(_sb_audit_test_sources audit_log_test.cpp)
sb_add_test(test_audit SOURCES ${_sb_audit_test_sources} LIBS sb_audit TORCH_FREE LABELS unit audit)
set_source_files_properties(${_sb_audit_test_sources} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
