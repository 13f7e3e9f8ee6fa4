#include "examples/viewer/audit_page.h"

#include <functional>

#include "common/audit/audit_log.h"
#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/util/fs.h"
#include "coordinator/store/audit_report.h"
#include "coordinator/store/expectation.h"
#include "coordinator/store/store.h"
#include "examples/viewer/html.h"
#include "examples/viewer/page_assets.h"

namespace sb::viewer {

namespace {

// Every "seq" member anywhere in the report: the records it lists.
void collect_seqs(const json::Value& value, std::vector<int64_t>& out) {
    if (value.is_object()) {
        for (const auto& [key, member] : value.as_object()) {
            if (key == "seq" && member.is_int()) {
                out.push_back(member.as_int());
            } else {
                collect_seqs(member, out);
            }
        }
    } else if (value.is_array()) {
        for (const json::Value& item : value.as_array()) collect_seqs(item, out);
    }
}

int64_t expectation_seq(const coord::Expectation& expectation) {
    return std::visit(
        [](const auto& e) -> int64_t {
            using T = std::decay_t<decltype(e)>;
            if constexpr (std::is_same_v<T, coord::RecordExpectation>) {
                return e.seq;
            } else if constexpr (std::is_same_v<T, net::AuditHead>) {
                return e.seq;
            } else {
                return e.audit_seq;
            }
        },
        expectation);
}

}  // namespace

Result<AuditPageData> read_audit(const std::filesystem::path& store,
                                 const std::vector<std::string>& receipt_files) {
    SB_ASSIGN_OR_RETURN(coord::StorePaths paths, coord::open_store(store));
    SB_ASSIGN_OR_RETURN(audit::VerifyReport verified,
                        audit::verify_log(paths.audit_log(), /*keep_records=*/true));
    AuditPageData out;
    out.store = store.string();
    // As `coordinator audit report --json` makes it (coordinator/commands/audit_command.cpp);
    // the browser test compares the two.
    out.report = coord::audit_report(verified.parsed);
    out.report["chain_ok"] = verified.ok;
    if (!verified.ok) {
        out.report["chain_problem"] = "line " + std::to_string(verified.bad_line) + " (seq " +
                                      std::to_string(verified.bad_seq) + "): " + verified.problem;
    }
    out.chain_ok = verified.ok;
    out.records = verified.records;
    out.head_hash = verified.last_hash;
    out.bad_line = verified.bad_line;
    out.bad_seq = verified.bad_seq;
    out.problem = verified.problem;
    out.torn_tail = verified.torn_tail;
    std::vector<int64_t> seqs;
    collect_seqs(out.report, seqs);
    for (int64_t seq : seqs) {
        if (seq >= 1 && seq <= static_cast<int64_t>(verified.parsed.size())) {
            out.hashes[seq] = verified.parsed[static_cast<size_t>(seq - 1)].hash;
        }
    }

    if (!receipt_files.empty()) {
        SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                            net::read_public_identity(paths.public_key()));
        for (const std::string& file : receipt_files) {
            ReceiptCheck check;
            check.file = file;
            Result<std::string> text = util::read_file(file, net::kMaxStatementBytes);
            if (!text.ok()) return text.status().with_prefix("--receipt (not a receipt?)");
            Result<coord::Expectation> parsed = coord::parse_expectation(*text);
            if (!parsed.ok()) {
                return parsed.status().with_prefix("--receipt " + file);
            }
            check.what = coord::describe_expectation(*parsed);
            check.seq = expectation_seq(*parsed);
            const Status status =
                coord::check_expectation(*parsed, verified.parsed, coordinator.signing_key);
            check.ok = status.ok();
            check.problem = status.ok() ? "" : status.message();
            out.receipts.push_back(std::move(check));
        }
    }
    return out;
}

json::Value audit_page_data(const AuditPageData& audit) {
    json::Object verify;
    verify["ok"] = audit.chain_ok;
    verify["records"] = audit.records;
    verify["head_hash"] = audit.head_hash;
    if (!audit.chain_ok) {
        verify["bad_line"] = audit.bad_line;
        verify["bad_seq"] = audit.bad_seq;
        verify["problem"] = audit.problem;
        verify["torn_tail"] = audit.torn_tail;
    }
    json::Object hashes;
    for (const auto& [seq, hash] : audit.hashes) hashes[std::to_string(seq)] = hash;
    // Arrays are sized first and filled in place: GCC 12 at -O3 takes a push_back of a fresh
    // json::Value for a read of uninitialized memory (-Wmaybe-uninitialized).
    json::Array receipts(audit.receipts.size());
    for (size_t i = 0; i < audit.receipts.size(); ++i) {
        const ReceiptCheck& r = audit.receipts[i];
        json::Object o;
        o["file"] = r.file;
        o["what"] = r.what;
        o["seq"] = r.seq;
        o["ok"] = r.ok;
        o["problem"] = r.problem;
        receipts[i] = std::move(o);
    }
    json::Object data;
    data["format"] = 1;
    data["store"] = audit.store;
    data["report"] = audit.report;
    data["verify"] = std::move(verify);
    data["hashes"] = std::move(hashes);
    data["receipts"] = std::move(receipts);
    return data;
}

Result<std::string> audit_page_html(const AuditPageData& audit, const std::string& title) {
    return fill_template(assets::audit_page_template(),
                         {{"TITLE", escape_html(title)},
                          {"STYLE", std::string(assets::page_style())},
                          {"DATA", json_for_script(audit_page_data(audit))},
                          {"SCRIPT", std::string(assets::audit_page_script())}});
}

}  // namespace sb::viewer
