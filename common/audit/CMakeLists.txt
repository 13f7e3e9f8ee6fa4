# The tamper-evident audit log. Nothing here uses LibTorch.
sb_add_library(sb_audit SOURCES audit_log.cpp PUBLIC sb_util)
