#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>

// Where code whose rules depend on time reads it: deadlines, heartbeats, expiry, summaries and
// rate limits take a `const Clock&` instead of calling std::chrono's clocks, so that a test can
// hold time still and step it (ManualClock) instead of sleeping and hoping. Programs pass
// Clock::real(). Waiting itself (a poll's timeout, a condition variable) stays on real time:
// only what a rule decides is read from the Clock, so a stepped clock changes what is decided
// at the next look, never how long anything blocks.
namespace sb::util {

class Clock {
public:
    using duration = std::chrono::steady_clock::duration;
    using time_point = std::chrono::steady_clock::time_point;
    using wall_time_point = std::chrono::system_clock::time_point;

    virtual ~Clock() = default;
    // Monotonic time, for intervals and deadlines.
    virtual time_point now() const = 0;
    // Calendar time, for what is recorded or compared with other machines (published_at, a
    // manifest's signing time).
    virtual wall_time_point wall_now() const = 0;

    // std::chrono::steady_clock and std::chrono::system_clock. Lives for the whole process.
    static const Clock& real();
};

// Milliseconds since the Unix epoch of a calendar time: what manifests, receipts and the audit
// log record ("published_at_ms", a manifest's signing time).
inline int64_t unix_ms(Clock::wall_time_point t) {
    return std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
}

// A clock that moves only when advance() is called. Starts far from the epoch (an hour of
// steady time in), so a default-constructed time_point, which code uses for "none", never equals
// a reading. Thread-safe: a test's thread steps it while the server's threads read it.
class ManualClock final : public Clock {
public:
    explicit ManualClock(wall_time_point wall_start = wall_time_point(
                             std::chrono::seconds(1767225600)));  // 2026-01-01T00:00:00Z
    time_point now() const override;
    wall_time_point wall_now() const override;
    // Moves both readings forward by `by` (>= 0).
    void advance(duration by);

private:
    mutable std::mutex mutex_;
    time_point now_;
    wall_time_point wall_;
};

}  // namespace sb::util
