# Tests of this folder come as one <topic>.cmake fragment per owner, included here in name order.
file(GLOB _sb_fragments CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT _sb_fragments)
foreach(fragment IN LISTS _sb_fragments)
    include(${fragment})
endforeach()
