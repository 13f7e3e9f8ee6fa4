# libFuzzer harnesses for the parsers of untrusted bytes (BVH, JSON/manifest, safetensors,
# protocol, bundles, audit log). Built only in a separate clang build with -DSB_FUZZ=ON (see
# .ci/fuzz): that build compiles only the torch-free libraries of common/ (with coverage and
# ASan/UBSan, set in the top-level CMakeLists.txt), which the harnesses link.
#
# sb_add_fuzzer(<name> SOURCES harness.cpp LIBS sb_<role> ...)
# The harness defines LLVMFuzzerTestOneInput; LIBS are the libraries whose parsers it calls.
# A seed corpus for fuzz_<name> lives in tests/fuzz/corpus/<name>/ (optional).
function(sb_add_fuzzer name)
    cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
    add_executable(${name} ${F_SOURCES})
    target_link_libraries(${name} PRIVATE ${F_LIBS})
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

file(GLOB _sb_fuzz_lists CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT _sb_fuzz_lists)
foreach(fragment IN LISTS _sb_fuzz_lists)
    include(${fragment})
endforeach()
