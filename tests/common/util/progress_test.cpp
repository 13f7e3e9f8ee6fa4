#include "common/util/progress.h"

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

namespace {

// Every line a meter wrote to `file`.
std::vector<std::string> lines_of(std::FILE* file) {
    std::rewind(file);
    std::vector<std::string> lines;
    char buf[512];
    while (std::fgets(buf, sizeof buf, file) != nullptr) lines.emplace_back(buf);
    return lines;
}

// A clock the test advances by hand: a meter's rates and throttling then follow from the
// steps the test takes, not from how fast the machine runs it.
class ManualClock {
public:
    void advance(std::chrono::milliseconds step) { now_ += step; }
    sb::util::ProgressMeter::Clock function() {
        return [this] { return now_; };
    }

private:
    std::chrono::steady_clock::time_point now_{};
};

// The number before " clips/s" in a progress line.
double clips_per_second(const std::string& line) {
    const size_t end = line.find(" clips/s");
    REQUIRE(end != std::string::npos);
    const size_t begin = line.rfind("| ", end);
    REQUIRE(begin != std::string::npos);
    return std::stod(line.substr(begin + 2, end - begin - 2));
}

}  // namespace

TEST_CASE("progress: a resumed run's rate counts only this run's work", "[util]") {
    std::FILE* file = std::tmpfile();
    REQUIRE(file != nullptr);
    {
        // A training run resumed at step 1000 of 2000, 32 clips per step, one step per 20 ms.
        ManualClock clock;
        sb::util::ProgressMeter meter("train", 2000, "steps", std::chrono::milliseconds(0), file,
                                      clock.function());
        for (int64_t step = 1001; step <= 1003; ++step) {
            clock.advance(std::chrono::milliseconds(20));
            meter.update(step, "loss 0.1", step * 32, "clips");
        }
    }
    const auto lines = lines_of(file);
    std::fclose(file);
    REQUIRE(lines.size() == 3);
    CHECK(lines[2].rfind("train 1003/2000 (50%) loss 0.1 |", 0) == 0);
    // 3 steps of 32 clips in 60 ms: 1600 clips/s. Counting the 1000 earlier steps too would
    // claim 534,933 clips/s.
    CHECK(clips_per_second(lines[2]) == Approx(1600.0));
    // 997 steps left at 50 steps/s.
    CHECK(lines[2].find("| ETA 19.9s") != std::string::npos);
}

TEST_CASE("progress: a fresh run counts every item and the last line says how long it took",
          "[util]") {
    std::FILE* file = std::tmpfile();
    REQUIRE(file != nullptr);
    {
        ManualClock clock;
        sb::util::ProgressMeter meter("train", 2, "steps", std::chrono::milliseconds(0), file,
                                      clock.function());
        clock.advance(std::chrono::milliseconds(500));
        meter.update(1, "", 32, "clips");
        clock.advance(std::chrono::milliseconds(500));
        meter.update(2, "", 64, "clips");
    }
    const auto lines = lines_of(file);
    std::fclose(file);
    REQUIRE(lines.size() == 2);
    CHECK(clips_per_second(lines[0]) == Approx(64.0));  // 32 clips in 0.5 s
    CHECK(lines[0].find("| ETA 0.5s") != std::string::npos);
    CHECK(clips_per_second(lines[1]) == Approx(64.0));  // 64 clips in 1 s
    CHECK(lines[1].find("| took 1.0s") != std::string::npos);
}

TEST_CASE("progress: prints the first step, then at most one line per interval, and the last",
          "[util]") {
    std::FILE* file = std::tmpfile();
    REQUIRE(file != nullptr);
    {
        ManualClock clock;
        sb::util::ProgressMeter meter("publish", 10, "bytes", std::chrono::milliseconds(2000), file,
                                      clock.function());
        for (int64_t done = 1; done <= 10; ++done) {
            clock.advance(std::chrono::milliseconds(700));  // lines due at 0.7, 2.8, 4.9 s, last
            meter.update(done);
        }
    }
    const auto lines = lines_of(file);
    std::fclose(file);
    REQUIRE(lines.size() == 4);
    CHECK(lines[0].rfind("publish 1/10 ", 0) == 0);
    CHECK(lines[1].rfind("publish 4/10 ", 0) == 0);
    CHECK(lines[2].rfind("publish 7/10 ", 0) == 0);
    CHECK(lines[3].rfind("publish 10/10 ", 0) == 0);
    CHECK(lines[3].find("| took 7.0s") != std::string::npos);
}
