# evaluate: the evaluation harness (Tables 1 and 2 of the paper) over a model store.
add_library(sb_evaluate STATIC evaluation.cpp)
target_link_libraries(sb_evaluate PUBLIC sb_coord_store sb_common sb_site)
sb_expose_headers(sb_evaluate examples/evaluate)
sb_set_warnings(sb_evaluate)
sb_use_torch_pch(sb_evaluate)

add_executable(evaluate main.cpp)
target_link_libraries(evaluate PRIVATE sb_evaluate sb_coord_transfer_flags)
sb_set_warnings(evaluate)
sb_use_torch_pch(evaluate)
