#pragma once

#include <chrono>
#include <cstddef>
#include <map>
#include <string>

// One token bucket per key (ServerLimits::rate_limit_per_second and rate_limit_burst): a key may
// send `burst` messages at once and `per_second` on average. Taking a token is a map lookup and
// a little arithmetic, so a key over its rate costs the server next to nothing. Memory: one
// bucket per key that sent recently; buckets that have refilled are forgotten once more than
// `max_keys` are held (a full bucket and no bucket mean the same). Not thread-safe (the server's
// loop thread owns it).
namespace sb::coord {

class KeyRateLimiter {
public:
    using time_point = std::chrono::steady_clock::time_point;

    KeyRateLimiter(double per_second, int burst, size_t max_keys = 4096)
        : per_second_(per_second), burst_(static_cast<double>(burst)), max_keys_(max_keys) {}

    // Takes one token from `key`'s bucket at `now`: false (and nothing taken) when it is empty.
    // `now` must not go backwards between calls.
    bool take(const std::string& key, time_point now);
    // How long from `now` until `key`'s bucket holds a token again (zero when it holds one).
    std::chrono::milliseconds wait(const std::string& key, time_point now) const;
    // Buckets held (keys that sent recently).
    size_t keys() const { return buckets_.size(); }

private:
    struct Bucket {
        double tokens = 0;    // at `refilled`
        time_point refilled;  // when `tokens` was last brought up to date
    };
    double tokens_at(const Bucket& bucket, time_point now) const;
    void forget_full(time_point now);

    double per_second_;
    double burst_;
    size_t max_keys_;
    std::map<std::string, Bucket> buckets_;
};

}  // namespace sb::coord
