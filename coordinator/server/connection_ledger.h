#pragma once

#include <chrono>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>

#include "common/util/status.h"

// The open connections of each registered key, counted from the moment ZAP admits the
// handshake (ServerLimits::max_connections_per_key), so a connection counts while it has not
// delivered a message yet: in its handshake, idle, or in the middle of its first message.
//
// Stable libzmq 4.3 does not say which TCP connection a ZAP request is for: the request carries
// the client's key and IP address only, a monitor's HANDSHAKE_SUCCEEDED event has no descriptor
// (its value is 0; ACCEPTED and DISCONNECTED have one), and a connection's key is known from the
// User-Id of the messages it delivers (ZMQ_SRCFD gives their descriptor). So a key's count is
//   its connections known by descriptor (they delivered a message)
//   + its admissions not matched to a connection yet.
// An admission is matched when a connection of that key delivers its first message (its
// oldest admission goes). One whose connection closes before any message stays unmatched; the
// server closes every connection that has delivered no message `first_message_timeout` after it
// was accepted, then calls expire_admissions(that instant): such a connection was accepted
// before its admission, so every admission older than the instant had its connection matched
// or closed. A key's open connections never exceed its count; the count exceeds them only by
// connections that closed before their first message, and only until their admission expires.
//
// Thread-safe: the ZAP thread calls admit(), the server's loop thread the rest.
namespace sb::coord {

class ConnectionLedger {
public:
    using Clock = std::chrono::steady_clock;

    explicit ConnectionLedger(int max_per_key) : max_per_key_(max_per_key) {}

    // A handshake of `key` passed the allowlist: counts it and returns true, or returns false
    // when `key` already has max_per_key connections (the handshake is then refused).
    bool admit(const std::string& key, Clock::time_point now);
    // Connection `fd` delivered a message of `key`. Its first: matched to the key's oldest
    // admission, or, when none is left (it came after its admission expired), counted only while
    // the key has fewer than max_per_key; otherwise Unavailable naming the limit (the server
    // refuses the message and closes the connection). A later message of the same key: OK.
    Status delivered(const std::string& key, int fd);
    // Connection `fd` closed (or its descriptor was reused by a new one): it stops counting.
    void closed(int fd);
    // Forgets admissions made before `instant` (see above).
    void expire_admissions(Clock::time_point instant);

    // The key connection `fd` delivered messages of, if any.
    std::optional<std::string> key_of(int fd) const;
    // Every key's connections known by descriptor.
    std::map<std::string, std::set<int>> known_connections() const;
    // Connections `key` holds: known by descriptor plus admissions not matched yet.
    int count(const std::string& key) const;
    int max_per_key() const { return max_per_key_; }

private:
    int count_locked(const std::string& key) const;

    const int max_per_key_;
    mutable std::mutex mutex_;
    std::map<int, std::string> key_by_fd_;
    std::map<std::string, std::set<int>> fds_by_key_;
    std::map<std::string, std::deque<Clock::time_point>> admissions_;  // oldest first
};

}  // namespace sb::coord
