sb_add_fuzzer(fuzz_protocol SOURCES ${CMAKE_CURRENT_LIST_DIR}/protocol_fuzz.cpp
              ${PROJECT_SOURCE_DIR}/common/net/protocol.cpp)
