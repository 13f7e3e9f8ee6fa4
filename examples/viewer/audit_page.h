#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/util/json.h"
#include "common/util/status.h"

// The auditor's page of `render audit`: one self-contained HTML file of a coordinator store's
// audit, made from the data `coordinator audit report --json` prints (the same functions over
// the same verified records), with the chain's verification and its head hash, each record's
// hash and the receipts peers kept, checked against the log. The page's script is
// examples/viewer/src/audit_page.js.
//
// Embedded data (<script type="application/json" id="sb-data">):
//   {"format": 1, "store": the store path given,
//    "report": exactly what `coordinator audit report --json` prints for the store,
//    "verify": {"ok", "records" (that verified), "head_hash" (the last good record's hash),
//               and when !ok "bad_line", "bad_seq", "problem", "torn_tail"},
//    "hashes": {"SEQ": hash} of every record the report lists by seq,
//    "receipts": [{"file", "what", "seq", "ok", "problem"}]}
namespace sb::viewer {

struct ReceiptCheck {
    std::string file;     // as given
    std::string what;     // "transfer receipt of ... (record 12)" (coord::describe_expectation)
    int64_t seq = 0;      // the record it vouches for
    bool ok = false;      // it verifies with the store's key and matches the log
    std::string problem;  // why not, when !ok
};

struct AuditPageData {
    std::string store;
    json::Value report;  // as `coordinator audit report --json`
    bool chain_ok = false;
    int64_t records = 0;
    std::string head_hash;
    int64_t bad_line = 0;
    int64_t bad_seq = 0;
    std::string problem;
    bool torn_tail = false;
    std::map<int64_t, std::string> hashes;  // seq -> record hash
    std::vector<ReceiptCheck> receipts;
};

// Reads and verifies the store's audit log and checks each receipt file (a transfer receipt,
// a publish receipt, an audit head or SEQ:HASH text) against it. Errors: a store that cannot be
// opened, an unreadable log or receipt file. A broken chain is not an error: the page shows it.
Result<AuditPageData> read_audit(const std::filesystem::path& store,
                                 const std::vector<std::string>& receipt_files);

json::Value audit_page_data(const AuditPageData& audit);

Result<std::string> audit_page_html(const AuditPageData& audit, const std::string& title);

}  // namespace sb::viewer
