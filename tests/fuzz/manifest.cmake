# The model manifest reader (what the coordinator parses from every upload), with the motion
# layout/standardization readers and the architecture checks it calls.
file(GLOB _sb_fuzz_motion_sources ${PROJECT_SOURCE_DIR}/common/motion/*.cpp)
sb_add_fuzzer(fuzz_manifest SOURCES ${CMAKE_CURRENT_LIST_DIR}/manifest_fuzz.cpp
              ${PROJECT_SOURCE_DIR}/common/model/manifest.cpp
              ${PROJECT_SOURCE_DIR}/common/model/config.cpp
              ${PROJECT_SOURCE_DIR}/common/bundle/safetensors.cpp
              ${_sb_fuzz_motion_sources})
