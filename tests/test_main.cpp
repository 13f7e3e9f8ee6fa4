// Catch2 main for every test executable: quiet logs unless SB_LOG says otherwise. It does not
// touch LibTorch, so test programs of torch-free code start in milliseconds; CTest runs every
// test with OMP_NUM_THREADS=1 (see tests/CMakeLists.txt) so LibTorch results are deterministic
// and tests do not fight over the two cores.
#define CATCH_CONFIG_RUNNER
#include <spdlog/spdlog.h>

#include <catch2/catch.hpp>
#include <cstdlib>

int main(int argc, char* argv[]) {
    spdlog::set_level(spdlog::level::warn);
    if (const char* env = std::getenv("SB_LOG"); env != nullptr) {
        spdlog::set_level(spdlog::level::from_str(env));
    }
    return Catch::Session().run(argc, argv);
}
