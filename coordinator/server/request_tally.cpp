#include "coordinator/server/request_tally.h"

namespace sb::coord {

namespace {

json::Object count_object(const std::map<std::string, uint64_t>& counts) {
    json::Object object;
    for (const auto& [kind, count] : counts) object[kind] = static_cast<int64_t>(count);
    return object;
}

}  // namespace

json::Object RequestTally::Counts::to_detail() const {
    json::Object detail;
    detail["requests"] = static_cast<int64_t>(total);
    detail["accepted"] = count_object(accepted);
    detail["refused"] = count_object(refused);
    detail["rate_limited"] = count_object(rate_limited);
    return detail;
}

std::string RequestTally::Counts::to_reason() const {
    std::string reason = std::to_string(total) + " request(s) counted:";
    const char* separator = " ";
    for (const auto& [outcome, counts] :
         {std::make_pair("accepted", &accepted), std::make_pair("refused", &refused),
          std::make_pair("rate limited", &rate_limited)}) {
        for (const auto& [kind, count] : *counts) {
            reason += separator + kind + " " + std::to_string(count) + " " + outcome;
            separator = ", ";
        }
    }
    return reason;
}

void RequestTally::add(const std::string& peer, std::string_view kind, Outcome outcome) {
    Counts& counts = counts_[peer];
    ++counts.total;
    switch (outcome) {
        case Outcome::kAccepted:
            ++counts.accepted[std::string(kind)];
            break;
        case Outcome::kRefused:
            ++counts.refused[std::string(kind)];
            break;
        case Outcome::kRateLimited:
            ++counts.rate_limited[std::string(kind)];
            break;
    }
}

}  // namespace sb::coord
