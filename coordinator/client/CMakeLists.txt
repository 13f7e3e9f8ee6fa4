# What a client runs to ask a coordinator for a transfer (`coordinator transfer --connect`).
sb_add_library(sb_coord_client SOURCES remote_audit.cpp remote_transfer.cpp PUBLIC sb_net sb_util)
