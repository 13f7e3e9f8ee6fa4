sb_add_fuzzer(fuzz_safetensors SOURCES ${CMAKE_CURRENT_LIST_DIR}/safetensors_fuzz.cpp LIBS sb_io)
