# The coordinator's state on disk and the rules over it; torch-free, no sockets.
sb_add_library(sb_coord_store
    SOURCES audit_report.cpp expectation.cpp model_store.cpp publication.cpp publish_policy.cpp
            registry.cpp sites.cpp store.cpp uploads.cpp withdrawals.cpp
    PUBLIC sb_audit sb_model_spec sb_net sb_privacy sb_util
    PRIVATE spdlog::spdlog)
