#include "common/util/progress.h"

#include <cstdio>

namespace sb::util {

std::string format_duration(double seconds) {
    char buf[64];
    if (seconds < 0) seconds = 0;
    if (seconds < 60) {
        std::snprintf(buf, sizeof(buf), "%.1fs", seconds);
    } else if (seconds < 3600) {
        auto s = static_cast<long>(seconds);
        std::snprintf(buf, sizeof(buf), "%ldm%02lds", s / 60, s % 60);
    } else {
        auto s = static_cast<long>(seconds);
        std::snprintf(buf, sizeof(buf), "%ldh%02ldm", s / 3600, (s % 3600) / 60);
    }
    return buf;
}

ProgressMeter::ProgressMeter(std::string label, int64_t total, std::string unit,
                             std::chrono::milliseconds interval, std::FILE* out, Clock clock)
    : clock_(std::move(clock)),
      label_(std::move(label)),
      total_(total),
      unit_(std::move(unit)),
      interval_(interval),
      start_(read_clock()),
      last_print_(start_),
      out_(out) {}

std::chrono::steady_clock::time_point ProgressMeter::read_clock() const {
    return clock_ ? clock_() : std::chrono::steady_clock::now();
}

double ProgressMeter::elapsed_seconds() const {
    return std::chrono::duration<double>(read_clock() - start_).count();
}

void ProgressMeter::update(int64_t done, const std::string& detail, int64_t items,
                           const std::string& items_unit) {
    const auto now = read_clock();
    if (start_done_ < 0) start_done_ = done > 0 ? done - 1 : 0;
    bool last = done >= total_;
    if (printed_ && !last && now - last_print_ < interval_) return;
    last_print_ = now;
    printed_ = true;
    double elapsed = std::chrono::duration<double>(now - start_).count();
    double units_done = static_cast<double>(done - start_done_);
    double rate = elapsed > 0 ? units_done / elapsed : 0.0;
    double eta = rate > 0 ? static_cast<double>(total_ - done) / rate : 0.0;
    std::string line = label_ + " " + std::to_string(done) + "/" + std::to_string(total_);
    if (total_ > 0) line += " (" + std::to_string(done * 100 / total_) + "%)";
    if (!detail.empty()) line += " " + detail;
    char buf[96];
    if (items >= 0 && elapsed > 0) {
        // `items` counts from 0 like `done`; this run did the share of them that its units are
        // (a run resumed at 1000 that reached 1003 did 3 units' items, not 1003 units').
        const double items_this_run =
            done > 0 ? static_cast<double>(items) * units_done / static_cast<double>(done)
                     : static_cast<double>(items);
        std::snprintf(buf, sizeof(buf), " | %.1f %s/s", items_this_run / elapsed,
                      items_unit.c_str());
    } else {
        std::snprintf(buf, sizeof(buf), " | %.2f %s/s", rate, unit_.c_str());
    }
    line += buf;
    // Before the first unit is done there is no rate to predict from.
    line += last       ? " | took " + format_duration(elapsed)
            : rate > 0 ? " | ETA " + format_duration(eta)
                       : std::string(" | ETA -");
    std::fprintf(out_, "%s\n", line.c_str());
    std::fflush(out_);
}

}  // namespace sb::util
