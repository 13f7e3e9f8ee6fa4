#include "common/util/log.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <string>

namespace sb::util {

void init_logging(std::string_view level) {
    std::string chosen(level);
    if (const char* env = std::getenv("SB_LOG"); env != nullptr && *env != '\0') chosen = env;
    auto logger = spdlog::stderr_color_mt("sb");
    spdlog::set_default_logger(logger);
    spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
    spdlog::set_level(spdlog::level::from_str(chosen));
}

}  // namespace sb::util
