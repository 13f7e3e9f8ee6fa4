#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/json.h"

// Handshakes the ZAP handler refused, counted in memory so that unauthenticated traffic costs the
// coordinator nothing durable: the server writes at most one audit record per interval from a
// summary (in total, per source address, per reason), never one record per handshake. Memory is
// bounded: at most `max_addresses` addresses are counted by name (the rest together) and at most
// `max_keys` keys are kept as examples.
namespace sb::coord {

struct RefusalSummary {
    uint64_t total = 0;
    std::map<std::string, uint64_t> by_address;  // at most max_addresses entries
    uint64_t other_addresses = 0;                // refusals from addresses beyond that
    std::map<std::string, uint64_t> by_reason;   // fixed reason names
    std::vector<std::string> keys;               // the first distinct keys refused (Z85)

    // The audit record's detail: {"refused", "addresses", "other_addresses", "reasons", "keys"};
    // "addresses" lists the `top` busiest addresses.
    json::Object to_detail(size_t top = 32) const;
};

class RefusalTally {
public:
    explicit RefusalTally(size_t max_addresses = 1024, size_t max_keys = 8)
        : max_addresses_(max_addresses), max_keys_(max_keys) {}

    // Counts one refused handshake. `reason` must be a fixed name, `address` is cut to 64 bytes.
    // Thread-safe (the ZAP thread adds, the loop thread takes).
    void add(std::string_view address, std::string_view reason, std::string_view key);
    // The counts since the last take (and resets them), or nothing when there were none.
    std::optional<RefusalSummary> take();

private:
    size_t max_addresses_;
    size_t max_keys_;
    std::mutex mutex_;
    RefusalSummary current_;
};

}  // namespace sb::coord
