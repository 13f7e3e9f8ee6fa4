#include "coordinator/server/audit_recorder.h"

#include <spdlog/spdlog.h>

#include "common/net/protocol.h"

namespace sb::coord {

Result<audit::Receipt> AuditRecorder::record(const std::string& peer, std::string kind,
                                             uint64_t size, std::string sha256,
                                             std::string decision, std::string reason,
                                             json::Object detail) {
    audit::Entry entry;
    entry.peer = peer.empty() ? "unauthenticated" : peer;
    entry.kind = std::move(kind);
    entry.size = size;
    entry.sha256 = std::move(sha256);
    entry.decision = std::move(decision);
    entry.reason = net::safe_message(reason, audit::kMaxReasonLength);
    entry.detail = std::move(detail);
    Result<audit::Receipt> receipt = log_->append(entry);
    if (!receipt.ok()) spdlog::error("audit: {}", receipt.status().message());
    return receipt;
}

}  // namespace sb::coord
