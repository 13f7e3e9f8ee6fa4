#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "common/audit/audit_log.h"
#include "common/util/json.h"
#include "common/util/status.h"

// The server's one way into its audit log (common/audit/audit_log.h): every part of the server
// (request handlers, connection policing, the registry thread, the broker) records through it.
// The log fails closed: a caller whose record cannot be written refuses the request with
// unavailable() and does nothing the log does not show. Thread-safe (AuditLog is).
namespace sb::coord {

class AuditRecorder {
public:
    explicit AuditRecorder(std::unique_ptr<audit::AuditLog> log) : log_(std::move(log)) {}

    // Appends one record; `peer` empty means "unauthenticated", `reason` is cut to
    // audit::kMaxReasonLength and made printable. A failure is logged once here.
    Result<audit::Receipt> record(const std::string& peer, std::string kind, uint64_t size,
                                  std::string sha256, std::string decision, std::string reason,
                                  json::Object detail = {});

    // What a request gets when its record cannot be written.
    static Status unavailable() { return Status::unavailable("audit log unavailable"); }

private:
    std::unique_ptr<audit::AuditLog> log_;
};

}  // namespace sb::coord
