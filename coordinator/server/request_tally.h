#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>

#include "common/util/json.h"

// Requests that change nothing - pings, listings, malformed messages and messages refused as
// rate limited - counted in memory per key, so that a peer sending many of them costs the
// coordinator no fsynced record each (the way RefusalTally counts refused handshakes). The
// server writes one "requests" audit record per key per ServerLimits::request_summary_interval
// (and at shutdown) from these counts; counts whose record could not be written are kept for
// the next one. Memory: one entry per registered key that sent such a request since its last
// summary, each with at most one counter per request kind and outcome (fixed names). Not
// thread-safe (the server's loop thread owns it).
namespace sb::coord {

class RequestTally {
public:
    enum class Outcome { kAccepted, kRefused, kRateLimited };

    // What one key sent since its last summary, by outcome and request kind.
    struct Counts {
        uint64_t total = 0;
        std::map<std::string, uint64_t> accepted;      // kind -> requests answered
        std::map<std::string, uint64_t> refused;       // kind -> requests refused (malformed)
        std::map<std::string, uint64_t> rate_limited;  // kind -> requests refused as rate limited

        // The record's detail: {"requests", "accepted", "refused", "rate_limited"} (each a
        // kind -> count object).
        json::Object to_detail() const;
        // The record's reason: "1200 request(s) counted: ping 200 accepted, ping 1000 rate
        // limited".
        std::string to_reason() const;
    };

    // Counts one request of `kind` (request_kind, or "malformed") from `peer`.
    void add(const std::string& peer, std::string_view kind, Outcome outcome);
    // Every key's counts since its last summary.
    const std::map<std::string, Counts>& counts() const { return counts_; }
    // `peer`'s counts were written.
    void forget(const std::string& peer) { counts_.erase(peer); }

private:
    std::map<std::string, Counts> counts_;
};

}  // namespace sb::coord
