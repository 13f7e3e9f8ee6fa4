#include <filesystem>
#include <iostream>
#include <optional>

#include "common/audit/audit_log.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/client/remote_audit.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/audit_report.h"
#include "coordinator/store/expectation.h"
#include "coordinator/store/store.h"

namespace sb::coord {

// ---- audit verify ----------------------------------------------------------------------------

Status AuditVerifyReport::verdict() const {
    if (!verified.ok) {
        return Status::corrupt(log.string() + ": line " + std::to_string(verified.bad_line) +
                               " (seq " + std::to_string(verified.bad_seq) +
                               "): " + verified.problem);
    }
    if (!receipt_problem.empty()) return Status::corrupt(log.string() + ": " + receipt_problem);
    return {};
}

Result<AuditVerifyReport> run_audit_verify(const AuditVerifyOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    const std::string& expect = options.expect;
    AuditVerifyReport report;
    report.log = paths.audit_log();
    report.expect = expect;
    if (!expect.empty()) {
        std::string text = expect;
        if (std::filesystem::is_regular_file(expect)) {
            SB_ASSIGN_OR_RETURN(text, util::read_file(expect, net::kMaxStatementBytes));
        }
        Result<Expectation> parsed = parse_expectation(text);
        if (!parsed.ok()) return parsed.status().with_prefix("--expect " + expect);
        report.expectation = std::move(*parsed);
    }
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                        net::read_public_identity(paths.public_key()));
    SB_ASSIGN_OR_RETURN(report.verified,
                        audit::verify_log(paths.audit_log(), report.expectation.has_value()));
    if (report.expectation) {
        Status receipt =
            check_expectation(*report.expectation, report.verified.parsed, coordinator.signing_key);
        if (!receipt.ok()) report.receipt_problem = receipt.message();
    }
    return report;
}

void print(const AuditVerifyReport& report, bool json, std::ostream& out) {
    const audit::VerifyReport& verified = report.verified;
    if (json) {
        json::Object o;
        o["ok"] = verified.ok && report.receipt_problem.empty();
        o["records"] = verified.records;
        o["last_hash"] = verified.last_hash;
        if (!verified.ok) {
            o["bad_line"] = verified.bad_line;
            o["bad_seq"] = verified.bad_seq;
            o["problem"] = verified.problem;
            o["torn_tail"] = verified.torn_tail;
        }
        if (report.expectation) {
            o["receipt"] = report.receipt_problem.empty() ? "matches" : report.receipt_problem;
        }
        out << json::dump_pretty(o);
        return;
    }
    if (!report.verdict().ok()) return;  // the command's error line says what is wrong
    out << "audit log ok: " << verified.records << " records, last hash " << verified.last_hash
        << "\n";
    if (report.expectation) out << describe_expectation(*report.expectation) << " matches\n";
}

int audit_verify_command(const std::vector<std::string>& args) {
    std::string store;
    AuditVerifyOptions options;
    bool as_json = false;
    cli::Command command(
        "coordinator audit verify --store DIR [--expect SEQ:HASH|FILE] [--json]",
        "Checks the audit log's hash chain and every record's own hash; names the first broken "
        "record (line, seq, what is wrong). --expect checks a statement a peer kept: SEQ:HASH "
        "(record SEQ must have hash HASH), or a file: a publish receipt (`site_trainer publish "
        "--json`), a transfer receipt (`coordinator transfer --connect ... --receipt FILE`) or an "
        "audit head (`coordinator audit head`). A file's signature must verify with this store's "
        "key and its record must say what it says. This catches a rewritten log, which a chain "
        "alone cannot.");
    command.add_string("--store", "DIR", "coordinator store", &store, true)
        .add_string("--expect", "SEQ:HASH|FILE", "a receipt or head a site or client kept",
                    &options.expect)
        .add_flag("--json", "print JSON", &as_json);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        options.store = store;
        SB_ASSIGN_OR_RETURN(AuditVerifyReport report, run_audit_verify(options));
        print(report, as_json);
        return report.verdict();
    });
}

// ---- audit report ----------------------------------------------------------------------------

Result<AuditReportReport> run_audit_report(const AuditReportOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    AuditReportReport report;
    SB_ASSIGN_OR_RETURN(report.verified,
                        audit::verify_log(paths.audit_log(), /*keep_records=*/true));
    const audit::VerifyReport& verified = report.verified;
    report.summary = audit_report(verified.parsed);
    report.summary["chain_ok"] = verified.ok;
    if (!verified.ok) {
        report.summary["chain_problem"] = "line " + std::to_string(verified.bad_line) + " (seq " +
                                          std::to_string(verified.bad_seq) +
                                          "): " + verified.problem;
    }
    return report;
}

void print(const AuditReportReport& report, bool json, std::ostream& out) {
    if (json) {
        out << json::dump_pretty(report.summary);
        return;
    }
    if (!report.verified.ok) {
        out << "WARNING: the chain breaks at line " << report.verified.bad_line << ": "
            << report.verified.problem << "; the report covers the records before it\n\n";
    }
    out << audit_report_text(report.summary);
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
        SB_ASSIGN_OR_RETURN(AuditReportReport report, run_audit_report({store}));
        print(report, as_json);
        return {};
    });
}

// ---- audit repair ----------------------------------------------------------------------------

Result<AuditRepairReport> run_audit_repair(const AuditRepairOptions& options) {
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(options.store));
    SB_ASSIGN_OR_RETURN(bool repaired, audit::repair_torn_tail(paths.audit_log()));
    return AuditRepairReport{repaired};
}

void print(const AuditRepairReport& report, std::ostream& out) {
    out << (report.repaired ? "repaired a torn last record (see `coordinator audit report`)\n"
                            : "nothing to repair: the audit log verifies\n");
}

int audit_repair_command(const std::vector<std::string>& args) {
    std::string store;
    cli::Command command(
        "coordinator audit repair --store DIR",
        "Repairs a torn last record (a crash mid-append): its bytes move to "
        "audit.log.torn-SEQ and an audit-repair record says so. Refuses to touch "
        "a chain broken anywhere else. `coordinator serve` does the same at start.");
    command.add_string("--store", "DIR", "coordinator store", &store, true);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(AuditRepairReport report, run_audit_repair({store}));
        print(report);
        return {};
    });
}

// ---- audit head ------------------------------------------------------------------------------

Status AuditHeadCommandOptions::validate() const {
    if (endpoint.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--connect must be tcp://HOST:PORT, got '" + endpoint +
                                        "'");
    }
    return {};
}

Result<AuditHeadReport> run_audit_head(const AuditHeadCommandOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    AuditHeadOptions fetch;
    fetch.endpoint = options.endpoint;
    fetch.key = options.key;
    fetch.coordinator_key = options.coordinator_key;
    fetch.timeout = options.timeout;
    SB_ASSIGN_OR_RETURN(net::AuditHead head, fetch_audit_head(fetch));
    SB_RETURN_IF_ERROR(
        util::write_file_atomic(options.out, json::dump_pretty(net::audit_head_to_json(head))));
    return AuditHeadReport{std::move(head), options.out};
}

void print(const AuditHeadReport& report, std::ostream& out) {
    out << "audit head: record " << report.head.seq << ", hash " << report.head.hash << ", "
        << report.head.time << " (saved to " << report.out.string() << ")\n";
}

int audit_head_command(const std::vector<std::string>& args) {
    AuditHeadCommandOptions options;
    std::string key;
    std::string coordinator_key;
    std::string out;
    int timeout_s = 10;
    cli::Command command(
        "coordinator audit head --connect tcp://HOST:PORT --key FILE --coordinator-key FILE "
        "--out FILE",
        "Asks a running coordinator for the signed head of its audit log (record number, hash, "
        "time) and saves it after checking the signature against --coordinator-key. An auditor "
        "checks a saved head later with `coordinator audit verify --expect FILE`.");
    command
        .add_string("--connect", "tcp://HOST:PORT", "the coordinator's endpoint", &options.endpoint,
                    true)
        .add_string("--key", "FILE", "this site's or client's site.key (site_trainer keygen)", &key,
                    true)
        .add_string("--coordinator-key", "FILE", "the coordinator's public key (coordinator.pub)",
                    &coordinator_key, true)
        .add_string("--out", "FILE", "where to save the head (JSON, replaced atomically)", &out,
                    true)
        .add_int("--timeout", "S", "seconds to wait for the answer (default 10)", &timeout_s, 1,
                 3600);
    return cli::run(
        "coordinator", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.key = key;
            options.coordinator_key = coordinator_key;
            options.out = out;
            options.timeout = std::chrono::seconds(timeout_s);
            SB_ASSIGN_OR_RETURN(AuditHeadReport report, run_audit_head(options));
            print(report);
            return {};
        });
}

}  // namespace sb::coord
