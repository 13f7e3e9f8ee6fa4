# `coordinator worker`: a transfer worker speaking Majordomo (common/net/mdp.h) to the coordinator's
# broker; it runs the server's TransferService on models it fetched and verified itself.
sb_add_library(sb_coord_worker
    SOURCES worker.cpp
    PUBLIC sb_coord_server sb_coord_store sb_bundle sb_net sb_util
    PRIVATE spdlog::spdlog
    TORCH)
