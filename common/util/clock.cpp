#include "common/util/clock.h"

#include <stdexcept>

namespace sb::util {

namespace {

class RealClock final : public Clock {
public:
    time_point now() const override { return std::chrono::steady_clock::now(); }
    wall_time_point wall_now() const override { return std::chrono::system_clock::now(); }
};

}  // namespace

const Clock& Clock::real() {
    static const RealClock clock;
    return clock;
}

ManualClock::ManualClock(wall_time_point wall_start)
    : now_(time_point{} + std::chrono::hours(1)), wall_(wall_start) {}

Clock::time_point ManualClock::now() const {
    std::lock_guard lock(mutex_);
    return now_;
}

Clock::wall_time_point ManualClock::wall_now() const {
    std::lock_guard lock(mutex_);
    return wall_;
}

void ManualClock::advance(duration by) {
    if (by < duration::zero()) throw std::invalid_argument("ManualClock::advance: a negative step");
    std::lock_guard lock(mutex_);
    now_ += by;
    wall_ += std::chrono::duration_cast<wall_time_point::duration>(by);
}

}  // namespace sb::util
