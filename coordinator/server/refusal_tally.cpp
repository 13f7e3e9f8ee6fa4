#include "coordinator/server/refusal_tally.h"

#include <algorithm>

#include "common/net/protocol.h"

namespace sb::coord {

json::Object RefusalSummary::to_detail(size_t top) const {
    std::vector<std::pair<std::string, uint64_t>> busiest(by_address.begin(), by_address.end());
    std::sort(busiest.begin(), busiest.end(), [](const auto& a, const auto& b) {
        return a.second != b.second ? a.second > b.second : a.first < b.first;
    });
    json::Object addresses;
    uint64_t rest = other_addresses;
    for (size_t i = 0; i < busiest.size(); ++i) {
        if (i < top) {
            addresses[busiest[i].first] = static_cast<int64_t>(busiest[i].second);
        } else {
            rest += busiest[i].second;
        }
    }
    json::Object reasons;
    for (const auto& [reason, count] : by_reason) reasons[reason] = static_cast<int64_t>(count);
    json::Array key_list;
    for (const std::string& key : keys) key_list.emplace_back(key);
    json::Object detail;
    detail["refused"] = static_cast<int64_t>(total);
    detail["addresses"] = std::move(addresses);
    detail["distinct_addresses"] = static_cast<int64_t>(by_address.size());
    detail["other_addresses"] = static_cast<int64_t>(rest);
    detail["reasons"] = std::move(reasons);
    detail["keys"] = std::move(key_list);
    return detail;
}

void RefusalTally::add(std::string_view address, std::string_view reason, std::string_view key) {
    std::string name = net::safe_message(address, 64);
    std::lock_guard guard(mutex_);
    ++current_.total;
    auto it = current_.by_address.find(name);
    if (it != current_.by_address.end()) {
        ++it->second;
    } else if (current_.by_address.size() < max_addresses_) {
        current_.by_address.emplace(std::move(name), 1);
    } else {
        ++current_.other_addresses;
    }
    ++current_.by_reason[std::string(reason)];
    if (current_.keys.size() < max_keys_ &&
        std::find(current_.keys.begin(), current_.keys.end(), key) == current_.keys.end()) {
        current_.keys.emplace_back(key);
    }
}

std::optional<RefusalSummary> RefusalTally::take() {
    std::lock_guard guard(mutex_);
    if (current_.total == 0) return std::nullopt;
    RefusalSummary out = std::move(current_);
    current_ = RefusalSummary{};
    return out;
}

}  // namespace sb::coord
