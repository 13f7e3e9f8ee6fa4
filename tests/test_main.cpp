// Catch2 main for every test executable: quiet logs and a single LibTorch thread, so results
// are deterministic and tests do not fight over the two cores.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>
#include <spdlog/spdlog.h>
#include <ATen/Parallel.h>

#include <cstdlib>

int main(int argc, char* argv[]) {
    spdlog::set_level(spdlog::level::warn);
    if (const char* env = std::getenv("SB_LOG"); env != nullptr) {
        spdlog::set_level(spdlog::level::from_str(env));
    }
    at::set_num_threads(1);
    return Catch::Session().run(argc, argv);
}
