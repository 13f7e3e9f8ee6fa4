# The coordinator's bundle acceptance: manifest, canonical form, weights header, tensors, values.
file(GLOB _sb_fuzz_bundle_motion_sources ${PROJECT_SOURCE_DIR}/common/motion/*.cpp)
sb_add_fuzzer(fuzz_bundle SOURCES ${CMAKE_CURRENT_LIST_DIR}/bundle_fuzz.cpp
              ${PROJECT_SOURCE_DIR}/common/bundle/bundle_check.cpp
              ${PROJECT_SOURCE_DIR}/common/bundle/ed25519.cpp
              ${PROJECT_SOURCE_DIR}/common/bundle/safetensors.cpp
              ${PROJECT_SOURCE_DIR}/common/model/manifest.cpp
              ${PROJECT_SOURCE_DIR}/common/model/config.cpp
              ${_sb_fuzz_bundle_motion_sources})
