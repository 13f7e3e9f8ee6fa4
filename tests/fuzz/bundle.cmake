# The coordinator's bundle acceptance: manifest, canonical form, weights header, tensors, values.
sb_add_fuzzer(fuzz_bundle SOURCES ${CMAKE_CURRENT_LIST_DIR}/bundle_fuzz.cpp LIBS sb_bundle sb_io)
