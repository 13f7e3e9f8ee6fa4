# sb_coordinator: the coordinator: registry, server, transfers; never reads raw data. main.cpp only dispatches.
add_library(sb_coordinator STATIC)
target_link_libraries(sb_coordinator PUBLIC sb_common)
sb_expose_headers(sb_coordinator coordinator)
sb_set_warnings(sb_coordinator)
sb_use_torch_pch(sb_coordinator)
file(GLOB _sb_coord_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM _sb_coord_sources ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
target_sources(sb_coordinator PRIVATE ${_sb_coord_sources})

add_executable(coordinator main.cpp)
target_link_libraries(coordinator PRIVATE sb_coordinator)
sb_set_warnings(coordinator)
sb_use_torch_pch(coordinator)
# Federation sources that do not touch LibTorch skip the precompiled header (6 s -> <1 s each).
set_source_files_properties(audit_command.cpp audit_report.cpp bundle_validation.cpp init_command.cpp
                            limits.cpp publication.cpp refusal_tally.cpp registry.cpp server.cpp
                            withdrawals.cpp
                            remote_transfer.cpp sites.cpp sites_command.cpp store.cpp uploads.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
