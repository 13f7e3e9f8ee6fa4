# The model manifest reader (what the coordinator parses from every upload), with the motion
# layout/standardization readers and the architecture checks it calls.
sb_add_fuzzer(fuzz_manifest SOURCES ${CMAKE_CURRENT_LIST_DIR}/manifest_fuzz.cpp LIBS sb_model_spec)
