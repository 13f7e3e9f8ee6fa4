#include "coordinator/server/connection_ledger.h"

#include <iterator>

namespace sb::coord {

int ConnectionLedger::count_locked(const std::string& key) const {
    int n = 0;
    if (auto known = fds_by_key_.find(key); known != fds_by_key_.end()) {
        n += static_cast<int>(known->second.size());
    }
    if (auto pending = admissions_.find(key); pending != admissions_.end()) {
        n += static_cast<int>(pending->second.size());
    }
    return n;
}

bool ConnectionLedger::admit(const std::string& key, Clock::time_point now) {
    std::lock_guard guard(mutex_);
    if (count_locked(key) >= max_per_key_) return false;
    admissions_[key].push_back(now);
    return true;
}

Status ConnectionLedger::delivered(const std::string& key, int fd) {
    std::lock_guard guard(mutex_);
    auto known = key_by_fd_.find(fd);
    if (known != key_by_fd_.end()) {
        if (known->second == key) return {};
        // A descriptor reused before its disconnect event was read: the old connection is gone.
        fds_by_key_[known->second].erase(fd);
        if (fds_by_key_[known->second].empty()) fds_by_key_.erase(known->second);
        key_by_fd_.erase(known);
    }
    auto pending = admissions_.find(key);
    if (pending != admissions_.end() && !pending->second.empty()) {
        pending->second.pop_front();
        if (pending->second.empty()) admissions_.erase(pending);
    } else if (count_locked(key) >= max_per_key_) {
        return Status::unavailable(
            "'" + key + "' already has " + std::to_string(count_locked(key)) +
            " open connections (max_connections_per_key = " + std::to_string(max_per_key_) +
            "); this one is closed: close another and try again");
    }
    key_by_fd_[fd] = key;
    fds_by_key_[key].insert(fd);
    return {};
}

void ConnectionLedger::closed(int fd) {
    std::lock_guard guard(mutex_);
    auto known = key_by_fd_.find(fd);
    if (known == key_by_fd_.end()) return;
    auto fds = fds_by_key_.find(known->second);
    if (fds != fds_by_key_.end()) {
        fds->second.erase(fd);
        if (fds->second.empty()) fds_by_key_.erase(fds);
    }
    key_by_fd_.erase(known);
}

void ConnectionLedger::expire_admissions(Clock::time_point instant) {
    std::lock_guard guard(mutex_);
    for (auto it = admissions_.begin(); it != admissions_.end();) {
        std::deque<Clock::time_point>& times = it->second;
        while (!times.empty() && times.front() < instant) times.pop_front();
        it = times.empty() ? admissions_.erase(it) : std::next(it);
    }
}

std::optional<std::string> ConnectionLedger::key_of(int fd) const {
    std::lock_guard guard(mutex_);
    auto known = key_by_fd_.find(fd);
    if (known == key_by_fd_.end()) return std::nullopt;
    return known->second;
}

std::map<std::string, std::set<int>> ConnectionLedger::known_connections() const {
    std::lock_guard guard(mutex_);
    return fds_by_key_;
}

int ConnectionLedger::count(const std::string& key) const {
    std::lock_guard guard(mutex_);
    return count_locked(key);
}

}  // namespace sb::coord
