target_sources(sb_common PRIVATE
    cli.cpp
    digest.cpp
    fs.cpp
    json.cpp
    log.cpp
    progress.cpp
    signals.cpp
    status.cpp)
# Nothing here uses LibTorch: skip the 600 MB precompiled header (6 s -> <1 s per file).
set_source_files_properties(cli.cpp digest.cpp fs.cpp json.cpp log.cpp progress.cpp signals.cpp
                            status.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
