#pragma once

#include <chrono>
#include <filesystem>
#include <string>

#include "common/net/protocol.h"
#include "common/util/status.h"

// The peer's side of `coordinator audit head --connect tcp://HOST:PORT --key FILE
// --coordinator-key FILE --out FILE`: asks a coordinator for the signed head of its audit log,
// so a site or client keeps proof of what the log held at that moment.
namespace sb::coord {

struct AuditHeadOptions {
    std::string endpoint;                   // tcp://HOST:PORT
    std::filesystem::path key;              // this peer's secret key file (site or client)
    std::filesystem::path coordinator_key;  // the coordinator's public key file (pinned)
    std::chrono::milliseconds timeout{10000};
};

// The head, checked: signed by the pinned coordinator key and naming it (kCorrupt otherwise).
Result<net::AuditHead> fetch_audit_head(const AuditHeadOptions& options);

}  // namespace sb::coord
