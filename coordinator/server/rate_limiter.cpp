#include "coordinator/server/rate_limiter.h"

#include <algorithm>
#include <cmath>

namespace sb::coord {

double KeyRateLimiter::tokens_at(const Bucket& bucket, time_point now) const {
    const double seconds =
        std::max(0.0, std::chrono::duration<double>(now - bucket.refilled).count());
    return std::min(burst_, bucket.tokens + seconds * per_second_);
}

void KeyRateLimiter::forget_full(time_point now) {
    for (auto it = buckets_.begin(); it != buckets_.end();) {
        if (tokens_at(it->second, now) >= burst_) {
            it = buckets_.erase(it);
        } else {
            ++it;
        }
    }
}

bool KeyRateLimiter::take(const std::string& key, time_point now) {
    auto it = buckets_.find(key);
    if (it == buckets_.end()) {
        if (buckets_.size() >= max_keys_) forget_full(now);
        it = buckets_.emplace(key, Bucket{burst_, now}).first;
    }
    Bucket& bucket = it->second;
    bucket.tokens = tokens_at(bucket, now);
    bucket.refilled = std::max(bucket.refilled, now);
    if (bucket.tokens < 1.0) return false;
    bucket.tokens -= 1.0;
    return true;
}

std::chrono::milliseconds KeyRateLimiter::wait(const std::string& key, time_point now) const {
    auto it = buckets_.find(key);
    if (it == buckets_.end()) return std::chrono::milliseconds(0);
    const double missing = 1.0 - tokens_at(it->second, now);
    if (missing <= 0) return std::chrono::milliseconds(0);
    return std::chrono::milliseconds(
        static_cast<int64_t>(std::ceil(missing / per_second_ * 1000.0)));
}

}  // namespace sb::coord
