# Tests of common/bundle. Each owner adds their sources to the list.
set(_sb_bundle_test_sources ed25519_test.cpp)
sb_add_test(test_bundle SOURCES ${_sb_bundle_test_sources} safetensors_test.cpp bundle_check_test.cpp
            LABELS unit bundle)
set_source_files_properties(${_sb_bundle_test_sources} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
