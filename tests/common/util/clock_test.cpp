#include "common/util/clock.h"

#include <catch2/catch.hpp>
#include <stdexcept>
#include <thread>
#include <vector>

namespace sb {
namespace {

using std::chrono::milliseconds;

TEST_CASE("clock: a manual clock stands still until it is advanced, then moves by the step",
          "[util][clock]") {
    util::ManualClock clock;
    const util::Clock& reader = clock;
    const auto start = reader.now();
    const auto wall_start = reader.wall_now();
    CHECK(start != util::Clock::time_point{});  // never the "none" of a default time_point
    CHECK(reader.now() == start);
    clock.advance(milliseconds(250));
    CHECK(reader.now() - start == milliseconds(250));
    CHECK(reader.wall_now() - wall_start == milliseconds(250));
    clock.advance(util::Clock::duration::zero());
    CHECK(reader.now() - start == milliseconds(250));
    CHECK_THROWS_AS(clock.advance(milliseconds(-1)), std::invalid_argument);
    CHECK(reader.now() - start == milliseconds(250));
}

TEST_CASE("clock: a manual clock's wall time starts where it is told", "[util][clock]") {
    const auto new_year = util::Clock::wall_time_point(std::chrono::seconds(1767225600));
    CHECK(util::ManualClock().wall_now() == new_year);
    const auto later = new_year + std::chrono::hours(24);
    CHECK(util::ManualClock(later).wall_now() == later);
}

TEST_CASE("clock: steps from several threads all count", "[util][clock]") {
    util::ManualClock clock;
    const auto start = clock.now();
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
        threads.emplace_back([&clock] {
            for (int i = 0; i < 1000; ++i) clock.advance(milliseconds(1));
        });
    }
    for (std::thread& thread : threads) thread.join();
    CHECK(clock.now() - start == milliseconds(4000));
}

TEST_CASE("clock: the real clock is the process's steady and system clocks", "[util][clock]") {
    const util::Clock& real = util::Clock::real();
    CHECK(&real == &util::Clock::real());
    const auto before = std::chrono::steady_clock::now();
    const auto reading = real.now();
    CHECK(reading >= before);
    CHECK(reading <= std::chrono::steady_clock::now());
    const auto wall_before = std::chrono::system_clock::now();
    const auto wall = real.wall_now();
    CHECK(wall >= wall_before);
    CHECK(wall <= std::chrono::system_clock::now());
}

}  // namespace
}  // namespace sb
