# sb::util: Status/Result, JSON, files, digests, command lines, logging, progress, signals,
# the clock.
# The bottom layer: it includes nothing else of the project.
sb_add_library(sb_util
    SOURCES cli.cpp clock.cpp digest.cpp fs.cpp heap.cpp json.cpp log.cpp names.cpp progress.cpp
            signals.cpp status.cpp
    PUBLIC Threads::Threads
    PRIVATE OpenSSL::Crypto spdlog::spdlog)
