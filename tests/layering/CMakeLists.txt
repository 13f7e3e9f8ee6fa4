# The layers of common/ are enforced at compile time (see common/CMakeLists.txt): each check
# compiles one file that includes <header> with exactly the include paths a source of <library>
# gets, and expects the compiler to say the header does not exist. A check that includes an
# allowed header must compile, so a failure of the others means "not found", not a broken setup.
#
# sb_layer_check(<library> <header> ALLOWED|FORBIDDEN)
# Each check is a target outside `all`; its CTest builds it (cmake --build) and reads the result.
function(sb_layer_check library header verdict)
    string(MAKE_C_IDENTIFIER "${library}_${header}" _id)
    set(_source ${CMAKE_CURRENT_BINARY_DIR}/${_id}.cpp)
    file(WRITE ${_source} "// ${library} including ${header}: ${verdict}\n#include \"${header}\"\n")
    add_library(layer_${_id} OBJECT EXCLUDE_FROM_ALL ${_source})
    # The include paths of a source of <library>: its own and its PUBLIC dependencies' roots.
    target_include_directories(layer_${_id} PRIVATE
        $<TARGET_PROPERTY:${library},INCLUDE_DIRECTORIES>)
    target_link_libraries(layer_${_id} PRIVATE $<TARGET_PROPERTY:${library},LINK_LIBRARIES>)
    set(_test "layering: ${library} may include ${header}")
    if(verdict STREQUAL "FORBIDDEN")
        set(_test "layering: ${library} cannot include ${header}")
    endif()
    add_test(NAME "${_test}"
             COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target layer_${_id})
    # One build of the build directory at a time (ninja does not lock it).
    set_tests_properties("${_test}" PROPERTIES LABELS "unit,layering" RESOURCE_LOCK sb_build_dir)
    if(verdict STREQUAL "FORBIDDEN")
        # Passes only on this exact error, not on any other failure of the build.
        set_tests_properties("${_test}" PROPERTIES
            PASS_REGULAR_EXPRESSION "${header}: No such file or directory")
    endif()
endfunction()

# Bottom layers cannot reach up.
sb_layer_check(sb_util common/model/manifest.h FORBIDDEN)
sb_layer_check(sb_util common/motion/motion.h FORBIDDEN)
sb_layer_check(sb_util common/util/json.h ALLOWED)
sb_layer_check(sb_motion common/model/config.h FORBIDDEN)
sb_layer_check(sb_motion common/util/status.h ALLOWED)
# File formats below the model, signing and bundle checks above it.
sb_layer_check(sb_io common/model/manifest.h FORBIDDEN)
sb_layer_check(sb_crypto common/bundle/bundle_check.h FORBIDDEN)
sb_layer_check(sb_model_spec common/bundle/bundle_check.h FORBIDDEN)
sb_layer_check(sb_model_spec common/io/safetensors.h ALLOWED)
sb_layer_check(sb_model common/bundle/bundle_check.h FORBIDDEN)
sb_layer_check(sb_bundle common/model/manifest.h ALLOWED)
# The torch-free model description cannot reach the denoiser.
sb_layer_check(sb_model_spec common/model/denoiser.h FORBIDDEN)
# net signs with sb_crypto, not through bundle/.
sb_layer_check(sb_net common/bundle/bundle_check.h FORBIDDEN)
sb_layer_check(sb_net common/crypto/ed25519.h ALLOWED)
# Torch-free leaves and the algorithm layers stay apart from the federation layers.
sb_layer_check(sb_metrics common/model/denoiser.h FORBIDDEN)
sb_layer_check(sb_audit common/net/protocol.h FORBIDDEN)
sb_layer_check(sb_diffusion common/net/transport.h FORBIDDEN)
# The two programs depend on common, never on each other.
sb_layer_check(sb_coord_commands site_trainer/trainer.h FORBIDDEN)
sb_layer_check(sb_site coordinator/server/server.h FORBIDDEN)
# The coordinator's parts: store below server, the client beside them, commands on top.
sb_layer_check(sb_coord_store coordinator/server/server.h FORBIDDEN)
sb_layer_check(sb_coord_store common/diffusion/transfer.h FORBIDDEN)
sb_layer_check(sb_coord_client coordinator/store/store.h FORBIDDEN)
sb_layer_check(sb_coord_server coordinator/commands/commands.h FORBIDDEN)
sb_layer_check(sb_coord_server coordinator/store/registry.h ALLOWED)
# The shared transfer flags see only the transfer's options, so examples/evaluate can link them.
sb_layer_check(sb_coord_transfer_flags coordinator/store/store.h FORBIDDEN)
sb_layer_check(sb_coord_transfer_flags common/diffusion/transfer.h ALLOWED)
