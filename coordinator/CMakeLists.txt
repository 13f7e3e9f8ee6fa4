# The coordinator: one library per part, linked only to the parts below it, so a wrong include
# fails the build (tests/layering checks it). main.cpp only dispatches.
#
#   sb_coord_commands  the `coordinator` subcommands      -> worker, server, client, store
#   sb_coord_worker    `coordinator worker` (MDP worker)  -> server (TransferService), store
#   sb_coord_server    the daemon, its bounds, transfers  -> store
#   sb_coord_client    the client side of a remote call   -> (common only)
#   sb_coord_store     on-disk state: registry, sites, uploads, withdrawals, audit report,
#                      publication rules and policy (torch-free)
#
# sb_add_library exposes each folder's headers as "coordinator/<part>/<header>".
foreach(part store client server worker commands)
    add_subdirectory(${part})
endforeach()

add_executable(coordinator main.cpp)
target_link_libraries(coordinator PRIVATE sb_coord_commands)
sb_set_warnings(coordinator)
sb_use_torch_pch(coordinator)
