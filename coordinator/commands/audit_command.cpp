#include <iostream>

#include "common/audit/audit_log.h"
#include "common/util/cli.h"
#include "common/util/json.h"
#include "coordinator/store/audit_report.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/store.h"

namespace sb::coord {

int audit_verify_command(const std::vector<std::string>& args) {
    std::string store;
    std::string expect;
    bool as_json = false;
    cli::Command command(
        "coordinator audit verify --store DIR [--expect SEQ:HASH] [--json]",
        "Checks the audit log's hash chain and every record's own hash; names the first broken "
        "record (line, seq, what is wrong). --expect checks a receipt a site kept: record SEQ "
        "must have hash HASH (this catches a rewritten log, which a chain alone cannot).");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--expect", "SEQ:HASH", "a receipt to check (from `site_trainer publish`)",
                    &expect)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        int64_t expect_seq = 0;
        std::string expect_hash;
        if (!expect.empty()) {
            auto colon = expect.find(':');
            if (colon == std::string::npos) {
                return Status::invalid_argument("--expect must be SEQ:HASH, got '" + expect + "'");
            }
            try {
                expect_seq = std::stoll(expect.substr(0, colon));
            } catch (const std::exception&) {
                return Status::invalid_argument("--expect: SEQ must be a number");
            }
            expect_hash = expect.substr(colon + 1);
        }
        SB_ASSIGN_OR_RETURN(audit::VerifyReport report,
                            audit::verify_log(paths.audit_log(), !expect.empty()));
        std::string receipt_problem;
        if (!expect.empty()) {
            if (expect_seq < 1 || expect_seq > static_cast<int64_t>(report.parsed.size())) {
                receipt_problem = "record " + std::to_string(expect_seq) +
                                  " is not in the verified log (" + std::to_string(report.records) +
                                  " records): the log was truncated or rewritten";
            } else if (report.parsed[static_cast<size_t>(expect_seq - 1)].hash != expect_hash) {
                receipt_problem = "record " + std::to_string(expect_seq) +
                                  " has a different hash than the receipt: the log was rewritten";
            }
        }
        if (as_json) {
            json::Object o;
            o["ok"] = report.ok && receipt_problem.empty();
            o["records"] = report.records;
            o["last_hash"] = report.last_hash;
            if (!report.ok) {
                o["bad_line"] = report.bad_line;
                o["bad_seq"] = report.bad_seq;
                o["problem"] = report.problem;
                o["torn_tail"] = report.torn_tail;
            }
            if (!expect.empty()) o["receipt"] = receipt_problem.empty() ? "matches" : receipt_problem;
            std::cout << json::dump_pretty(o);
        }
        if (!report.ok) {
            return Status::corrupt(paths.audit_log().string() + ": line " +
                                   std::to_string(report.bad_line) + " (seq " +
                                   std::to_string(report.bad_seq) + "): " + report.problem);
        }
        if (!receipt_problem.empty()) {
            return Status::corrupt(paths.audit_log().string() + ": " + receipt_problem);
        }
        if (!as_json) {
            std::cout << "audit log ok: " << report.records << " records, last hash "
                      << report.last_hash << "\n";
            if (!expect.empty()) std::cout << "receipt " << expect << " matches\n";
        }
        return {};
    });
}

int audit_report_command(const std::vector<std::string>& args) {
    std::string store;
    bool as_json = false;
    cli::Command command("coordinator audit report --store DIR [--json]",
                         "Summarises what crossed the boundary: bundles accepted and refused per "
                         "site, transfer requests and replies per client, refused connections, "
                         "malformed messages, operator actions, everything else. Verifies the "
                         "chain first and reports only up to the first broken record.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        SB_ASSIGN_OR_RETURN(audit::VerifyReport verified,
                            audit::verify_log(paths.audit_log(), /*keep_records=*/true));
        json::Value report = audit_report(verified.parsed);
        report["chain_ok"] = verified.ok;
        if (!verified.ok) {
            report["chain_problem"] = "line " + std::to_string(verified.bad_line) + " (seq " +
                                      std::to_string(verified.bad_seq) + "): " + verified.problem;
        }
        if (as_json) {
            std::cout << json::dump_pretty(report);
        } else {
            if (!verified.ok) {
                std::cout << "WARNING: the chain breaks at line " << verified.bad_line << ": "
                          << verified.problem << "; the report covers the records before it\n\n";
            }
            std::cout << audit_report_text(report);
        }
        return {};
    });
}

int audit_repair_command(const std::vector<std::string>& args) {
    std::string store;
    cli::Command command("coordinator audit repair --store DIR",
                         "Repairs a torn last record (a crash mid-append): its bytes move to "
                         "audit.log.torn-SEQ and an audit-repair record says so. Refuses to touch "
                         "a chain broken anywhere else. `coordinator serve` does the same at start.");
    command.add_string("--store", "DIR", "coordinator store", &store, true);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(store));
        SB_ASSIGN_OR_RETURN(bool repaired, audit::repair_torn_tail(paths.audit_log()));
        std::cout << (repaired ? "repaired a torn last record (see `coordinator audit report`)\n"
                               : "nothing to repair: the audit log verifies\n");
        return {};
    });
}

}  // namespace sb::coord
