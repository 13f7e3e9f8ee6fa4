# The tamper-evident audit log. Nothing here uses LibTorch.
set(_sb_audit_sources audit_log.cpp)
target_sources(sb_common PRIVATE ${_sb_audit_sources})
set_source_files_properties(${_sb_audit_sources} TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
