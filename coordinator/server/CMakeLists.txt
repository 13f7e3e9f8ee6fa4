# The daemon (`coordinator serve`): sockets, ZAP, its bounds, bundle checks and the transfer workers.
sb_add_library(sb_coord_server
    SOURCES audit_recorder.cpp broker.cpp broker_model_service.cpp broker_results.cpp
            bundle_validation.cpp connection_ledger.cpp
            connection_policy.cpp job_queue.cpp limits.cpp local_transfer.cpp publish_commit.cpp
            rate_limiter.cpp receipts.cpp refusal_tally.cpp registry_index.cpp replies.cpp
            request_handlers.cpp request_tally.cpp server.cpp transfer_cost.cpp
            transfer_service.cpp
    PUBLIC sb_coord_store sb_bundle sb_crypto sb_diffusion sb_net sb_audit sb_util
    PRIVATE spdlog::spdlog
    TORCH)
# Sources that do not touch LibTorch skip the precompiled header (6 s -> <1 s each).
set_source_files_properties(audit_recorder.cpp broker.cpp broker_model_service.cpp
                            broker_results.cpp bundle_validation.cpp
                            connection_ledger.cpp connection_policy.cpp job_queue.cpp limits.cpp
                            local_transfer.cpp publish_commit.cpp rate_limiter.cpp receipts.cpp
                            refusal_tally.cpp registry_index.cpp replies.cpp request_handlers.cpp
                            request_tally.cpp server.cpp transfer_cost.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
