#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>

namespace sb::util {

// Progress of long work on stderr: "train 120/500 (24%) loss 0.1234 | 45.1 clips/s | ETA 1m20s".
// Throttled to one line per `interval`, plus the first and the last step. Rates and the ETA
// count only the work of this run: a resumed run's first update may start at any `done`.
class ProgressMeter {
public:
    // Where the meter reads the time; empty: std::chrono::steady_clock::now (tests inject a
    // clock they advance themselves, so rates and throttling do not depend on the machine).
    using Clock = std::function<std::chrono::steady_clock::time_point()>;

    ProgressMeter(std::string label, int64_t total, std::string unit = "steps",
                  std::chrono::milliseconds interval = std::chrono::milliseconds(2000),
                  std::FILE* out = stderr, Clock clock = {});

    // `done` units finished so far; `detail` is appended ("loss 0.1234"); `items` counts what
    // the rate is about (clips, in total like `done`) when it differs from units.
    void update(int64_t done, const std::string& detail = "", int64_t items = -1,
                const std::string& items_unit = "");
    // Seconds since construction.
    double elapsed_seconds() const;

private:
    std::chrono::steady_clock::time_point read_clock() const;

    Clock clock_;
    std::string label_;
    int64_t total_;
    std::string unit_;
    std::chrono::milliseconds interval_;
    std::chrono::steady_clock::time_point start_;
    std::chrono::steady_clock::time_point last_print_;
    std::FILE* out_;
    int64_t start_done_ = -1;  // units done before this run's first update's unit
    bool printed_ = false;
};

// "1h02m", "3m20s", "12.3s".
std::string format_duration(double seconds);

}  // namespace sb::util
