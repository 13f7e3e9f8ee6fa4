#pragma once

#include <string_view>

namespace sb::util {

// Sends spdlog's default logger to stderr with a compact "[time] [level] message" pattern.
// `level` is one of trace, debug, info, warn, error, off; the environment variable SB_LOG
// overrides it. Safe to call more than once.
void init_logging(std::string_view level = "info");

}  // namespace sb::util
