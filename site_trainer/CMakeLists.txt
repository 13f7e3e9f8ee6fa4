# sb_site: what runs at a site, next to the private data. main.cpp only dispatches.
add_library(sb_site STATIC)
target_link_libraries(sb_site PUBLIC sb_common)
sb_expose_headers(sb_site site_trainer)
sb_set_warnings(sb_site)
sb_use_torch_pch(sb_site)
# Commands that do not touch LibTorch may set SKIP_PRECOMPILE_HEADERS on their sources.
file(GLOB _sb_site_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM _sb_site_sources ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
target_sources(sb_site PRIVATE ${_sb_site_sources})
set_source_files_properties(inspect_command.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)

add_executable(site_trainer main.cpp)
target_link_libraries(site_trainer PRIVATE sb_site)
sb_set_warnings(site_trainer)
sb_use_torch_pch(site_trainer)
set_source_files_properties(keygen_command.cpp publish_command.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
