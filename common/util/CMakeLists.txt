target_sources(sb_common PRIVATE
    cli.cpp
    digest.cpp
    fs.cpp
    heap.cpp
    json.cpp
    log.cpp
    progress.cpp
    signals.cpp
    status.cpp)
# Nothing here uses LibTorch: skip the 600 MB precompiled header (6 s -> <1 s per file).
# Source properties are per directory: TARGET_DIRECTORY makes them apply to sb_common, which
# common/CMakeLists.txt defines (without it the PCH was still forced onto these files).
set_source_files_properties(cli.cpp digest.cpp fs.cpp heap.cpp json.cpp log.cpp progress.cpp signals.cpp
                            status.cpp TARGET_DIRECTORY sb_common
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
