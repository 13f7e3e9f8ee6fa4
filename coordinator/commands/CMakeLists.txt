# The `coordinator` subcommands (init, serve, sites, models, transfer, audit) and bulk transfers.
sb_add_library(sb_coord_commands
    SOURCES audit_command.cpp bulk_done_marker.cpp bulk_manifest.cpp bulk_transfer.cpp
            bulk_transfer_command.cpp commands.cpp init_command.cpp serve_command.cpp
            sites_command.cpp transfer_command.cpp worker_command.cpp
    PUBLIC sb_coord_worker sb_coord_server sb_coord_client sb_coord_store sb_coord_transfer_flags
           sb_common
    PRIVATE spdlog::spdlog
    TORCH)
set_source_files_properties(audit_command.cpp init_command.cpp sites_command.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
# The transfer options' flags, one definition for `coordinator transfer` (single and --batch) and
# examples/evaluate. No LibTorch code, only TransferOptions' header: no precompiled header.
sb_add_library(sb_coord_transfer_flags SOURCES transfer_flags.cpp HEADERS transfer_flags.h
               PUBLIC sb_diffusion sb_util)
