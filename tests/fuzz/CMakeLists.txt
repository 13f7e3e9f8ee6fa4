# libFuzzer harnesses for the parsers of untrusted bytes (BVH, JSON/manifest, safetensors,
# protocol). Built only in a separate clang build with -DSB_FUZZ=ON (see .ci/fuzz): that build
# compiles just the parsers, which never include LibTorch, with coverage and ASan/UBSan.
#
# sb_add_fuzzer(<name> SOURCES harness.cpp ${PROJECT_SOURCE_DIR}/common/<role>/x.cpp ...)
# The harness defines LLVMFuzzerTestOneInput; list every project source it needs.
# A seed corpus for fuzz_<name> lives in tests/fuzz/corpus/<name>/ (optional).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SB_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++")
endif()

set(_sb_fuzz_flags -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -g -O1)
file(GLOB _sb_util_sources ${PROJECT_SOURCE_DIR}/common/util/*.cpp)
add_library(sb_fuzz_util STATIC ${_sb_util_sources})
target_include_directories(sb_fuzz_util PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(sb_fuzz_util PUBLIC ${_sb_fuzz_flags})
target_link_libraries(sb_fuzz_util PUBLIC OpenSSL::Crypto spdlog::spdlog Threads::Threads)
target_link_options(sb_fuzz_util PUBLIC -fsanitize=address,undefined)

function(sb_add_fuzzer name)
    cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
    add_executable(${name} ${F_SOURCES})
    target_link_libraries(${name} PRIVATE sb_fuzz_util ${F_LIBS})
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

file(GLOB _sb_fuzz_lists CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
list(SORT _sb_fuzz_lists)
foreach(fragment IN LISTS _sb_fuzz_lists)
    include(${fragment})
endforeach()
