#pragma once

#include <string>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/util/json.h"

// `coordinator audit report`: what crossed the boundary, from the audit records.
//   sites:   per site, bundles accepted (style/version) and refused (with reasons), upload bytes
//   clients: per client, transfers requested (accepted/refused), motions sent back (bytes)
//   workers: per transfer worker, READYs, jobs sent, replies, times lost, model chunks fetched
//   transfers: every transfer's answer and where it ran ("coordinator" or "worker NAME")
//   refused_connections: keys ZAP turned away
//   malformed: messages that were not valid protocol, per peer
//   operator: allowlist and style changes
//   other: every other (peer, kind, decision) with its count
namespace sb::coord {

json::Value audit_report(const std::vector<audit::Record>& records);
// The same report for people.
std::string audit_report_text(const json::Value& report);

}  // namespace sb::coord
