# The shared code, one static library per role folder. Each library links only the libraries it
# may use and exposes only its own headers (sb_expose_headers), so an include against the
# arrows fails to compile (tests/layering checks it). docs/architecture.md explains the layers.
#
#   layer 4   sb_diffusion* -> sb_model, sb_motion
#             sb_bundle     -> sb_crypto, sb_model_spec (PRIVATE sb_io)
#             sb_net        -> sb_crypto, cppzmq
#   layer 3   sb_model*     -> sb_model_spec, sb_io_torch, BLAS
#   layer 2   sb_model_spec -> sb_io, sb_motion
#             sb_io_torch*  -> sb_io
#   layer 1   sb_crypto  sb_io  sb_motion  sb_metrics  sb_audit  sb_privacy  -> sb_util
#   layer 0   sb_util                                            (* uses LibTorch)
#
# sb_common links them all, for the programs (site_trainer, coordinator, examples) and the tests.
# The fuzz build (SB_FUZZ) builds only the torch-free libraries.

# sb_add_library(<name> SOURCES ... [HEADERS h ...] [PUBLIC dep ...] [PRIVATE dep ...] [TORCH])
# A static library of this folder. HEADERS: the headers it exposes (default: every *.h of the
# folder). TORCH: it uses LibTorch, so it links torch and reuses the precompiled header.
function(sb_add_library name)
    cmake_parse_arguments(L "TORCH" "" "SOURCES;HEADERS;PUBLIC;PRIVATE" ${ARGN})
    add_library(${name} STATIC ${L_SOURCES})
    file(RELATIVE_PATH _folder ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
    if(NOT L_HEADERS)
        file(GLOB L_HEADERS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS
             ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
    endif()
    sb_expose_headers(${name} ${_folder} ${L_HEADERS})
    target_link_libraries(${name} PUBLIC ${L_PUBLIC} PRIVATE ${L_PRIVATE})
    sb_set_warnings(${name})
    if(L_TORCH)
        target_link_libraries(${name} PUBLIC torch)
        sb_use_torch_pch(${name})
    endif()
endfunction()

if(NOT SB_FUZZ)
    # <torch/torch.h> costs ~15 s per file: this target compiles it once as a precompiled header
    # (model/torch_pch.h) and every target that uses LibTorch reuses it (sb_use_torch_pch).
    file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/torch_pch.cpp
         CONTENT "// The object of the precompiled torch header's own target.\n")
    add_library(sb_torch_pch OBJECT ${CMAKE_CURRENT_BINARY_DIR}/torch_pch.cpp)
    target_link_libraries(sb_torch_pch PRIVATE torch)
    sb_set_warnings(sb_torch_pch)
    target_precompile_headers(sb_torch_pch PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/model/torch_pch.h)
endif()

foreach(role util crypto io motion metrics audit privacy model bundle net diffusion)
    add_subdirectory(${role})
endforeach()

if(NOT SB_FUZZ)
    add_library(sb_common INTERFACE)
    target_link_libraries(sb_common INTERFACE
        sb_util sb_crypto sb_io sb_io_torch sb_motion sb_metrics sb_audit sb_model_spec sb_model
        sb_bundle sb_net sb_diffusion sb_privacy
        # used directly by the programs and tests
        torch OpenSSL::Crypto cppzmq spdlog::spdlog Threads::Threads)
endif()
