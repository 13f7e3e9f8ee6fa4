# sb_common: everything both sides share (motion, model, diffusion, metrics, bundle, net, audit,
# util). Each role folder adds its own sources with target_sources() in its CMakeLists.txt.
add_library(sb_common STATIC)
target_include_directories(sb_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sb_common PUBLIC torch OpenSSL::Crypto cppzmq spdlog::spdlog cereal::cereal
                                       PNG::PNG Threads::Threads)
sb_set_warnings(sb_common)
# <torch/torch.h> costs ~15 s per file; compile it once and reuse it from every target.
target_precompile_headers(sb_common PRIVATE ${PROJECT_SOURCE_DIR}/common/util/torch_pch.h)

add_subdirectory(util)
foreach(role motion model diffusion metrics bundle net audit privacy)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${role}/CMakeLists.txt)
        add_subdirectory(${role})
    endif()
endforeach()
