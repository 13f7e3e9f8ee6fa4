#include "common/util/progress.h"

#include <catch2/catch.hpp>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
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
        // A training run resumed at step 1000 of 2000, 32 clips per step.
        sb::util::ProgressMeter meter("train", 2000, "steps", std::chrono::milliseconds(0), file);
        for (int64_t step = 1001; step <= 1003; ++step) {
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
            meter.update(step, "loss 0.1", step * 32, "clips");
        }
    }
    const auto lines = lines_of(file);
    std::fclose(file);
    REQUIRE(lines.size() == 3);
    CHECK(lines[2].rfind("train 1003/2000 (50%) loss 0.1 |", 0) == 0);
    // 3 steps of 32 clips in >= 60 ms: at most 1600 clips/s. Counting the 1000 earlier steps
    // too would claim more than 500,000.
    const double rate = clips_per_second(lines[2]);
    CHECK(rate > 0.0);
    CHECK(rate <= 1600.0 * 1.01);
    // 997 steps left at <= 50 steps/s: the ETA is at least 19.9 s, printed as a duration.
    CHECK(lines[2].find("ETA ") != std::string::npos);
    CHECK(lines[2].find("ETA 0.") == std::string::npos);
}

TEST_CASE("progress: a fresh run counts every item and the last line says how long it took",
          "[util]") {
    std::FILE* file = std::tmpfile();
    REQUIRE(file != nullptr);
    {
        sb::util::ProgressMeter meter("train", 2, "steps", std::chrono::milliseconds(0), file);
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        meter.update(1, "", 32, "clips");
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        meter.update(2, "", 64, "clips");
    }
    const auto lines = lines_of(file);
    std::fclose(file);
    REQUIRE(lines.size() == 2);
    // 64 clips in >= 40 ms, and (on any machine that runs this suite) in well under 4 s.
    const double rate = clips_per_second(lines[1]);
    CHECK(rate <= 1600.0 * 1.01);
    CHECK(rate >= 16.0);
    CHECK(lines[1].find("took ") != std::string::npos);
}
