#pragma once

#include <cstdint>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "coordinator/store/expectation.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"

// The coordinator subcommands. Each `x_command` takes the words after its name and returns an
// exit code (0 ok, 1 runtime error, 2 usage error; see sb::cli): it parses the words into an
// XOptions, calls run_x (the work, no printing) and prints the XReport with print(). Tests call
// run_x in process. An XOptions' validate() is the command's usage check (exit 2); run_x checks
// it too, then fails with the runtime error (exit 1) a command would print.
namespace sb::coord {

int main(int argc, char** argv);

int init_command(const std::vector<std::string>& args);
int sites_add_command(const std::vector<std::string>& args);
int sites_list_command(const std::vector<std::string>& args);
int sites_revoke_command(const std::vector<std::string>& args);
int styles_assign_command(const std::vector<std::string>& args);
int models_command(const std::vector<std::string>& args);
// models withdraw --store DIR --style S --version V --reason TEXT.
int models_withdraw_command(const std::vector<std::string>& args);
int audit_verify_command(const std::vector<std::string>& args);
int audit_report_command(const std::vector<std::string>& args);
int audit_repair_command(const std::vector<std::string>& args);
// audit head --connect ... --key FILE --coordinator-key FILE --out FILE: save the signed head.
int audit_head_command(const std::vector<std::string>& args);
int serve_command(const std::vector<std::string>& args);
// transfer --store DIR --from A --to B --motion IN --out OUT [...] (transfer_command.h).
int transfer_command(const std::vector<std::string>& args);
// Scale-out (issue 16): worker --connect tcp://HOST:PORT --key FILE --coordinator-key FILE.
int worker_command(const std::vector<std::string>& args);

// ---- init ------------------------------------------------------------------------------------
struct InitOptions {
    std::filesystem::path store;  // directory of the new store (created if missing)
    StoreConfig config;           // coordinator.json's defaults (publish policy from the flags)
};
struct InitReport {
    std::filesystem::path store;
    std::filesystem::path public_key;  // what peers pin: STORE/keys/coordinator.pub
    std::string fingerprint;           // of the coordinator's keys, to read out of band
};
Result<InitReport> run_init(const InitOptions& options);
void print(const InitReport& report, std::ostream& out = std::cout);

// ---- sites add | list | revoke, styles assign ------------------------------------------------
struct SitesAddOptions {
    std::filesystem::path store;
    std::string name;           // the peer's name (the name rule)
    std::filesystem::path pub;  // its site.pub
    std::string role = "site";  // "site" or "client"

    Status validate() const;
};
struct SitesAddReport {
    SiteEntry entry;
    std::string fingerprint;
};
Result<SitesAddReport> run_sites_add(const SitesAddOptions& options);
void print(const SitesAddReport& report, std::ostream& out = std::cout);

struct SitesListOptions {
    std::filesystem::path store;
};
struct SitesListReport {
    SiteList list;
    StyleAssignments assigned;
};
Result<SitesListReport> run_sites_list(const SitesListOptions& options);
void print(const SitesListReport& report, bool json, std::ostream& out = std::cout);

struct SitesRevokeOptions {
    std::filesystem::path store;
    std::string name;
};
struct SitesRevokeReport {
    SiteEntry entry;  // as revoked (revoked_at set)
};
Result<SitesRevokeReport> run_sites_revoke(const SitesRevokeOptions& options);
void print(const SitesRevokeReport& report, std::ostream& out = std::cout);

struct StylesAssignOptions {
    std::filesystem::path store;
    std::string style;  // the name rule
    std::string site;   // a registered, not revoked peer with the role site

    Status validate() const;
};
struct StylesAssignReport {
    std::string style;
    std::string site;
    std::string previous;  // the site it belonged to before, empty if none
};
Result<StylesAssignReport> run_styles_assign(const StylesAssignOptions& options);
void print(const StylesAssignReport& report, std::ostream& out = std::cout);

// ---- models, models withdraw -----------------------------------------------------------------
struct ModelsOptions {
    std::filesystem::path store;
};
struct ModelsReport {
    std::filesystem::path models_dir;    // STORE/models
    std::vector<RegistryEntry> entries;  // by style, then version
};
Result<ModelsReport> run_models(const ModelsOptions& options);
void print(const ModelsReport& report, bool json, std::ostream& out = std::cout);

struct ModelsWithdrawOptions {
    std::filesystem::path store;
    std::string style;
    int64_t version = 0;  // >= 1
    std::string reason;   // shown to clients whose transfers are refused

    Status validate() const;
};
Result<Withdrawal> run_models_withdraw(const ModelsWithdrawOptions& options);
void print(const Withdrawal& report, std::ostream& out = std::cout);

// ---- audit verify | report | repair ----------------------------------------------------------
struct AuditVerifyOptions {
    std::filesystem::path store;
    std::string expect;  // "SEQ:HASH" or a statement file (expectation.h) to check; empty: none
};
struct AuditVerifyReport {
    std::filesystem::path log;
    audit::VerifyReport verified;
    std::string expect;                      // the --expect argument, empty if none
    std::optional<Expectation> expectation;  // what it says (expectation.h)
    std::string receipt_problem;             // empty when the statement matches (or none was given)

    // Ok when the chain verifies and the receipt (if any) matches; else Corrupt naming the first
    // broken record or the receipt's problem.
    Status verdict() const;
};
// A broken chain is a report (verdict() says so), not an error: errors are a missing store, an
// unreadable log, a malformed --expect.
Result<AuditVerifyReport> run_audit_verify(const AuditVerifyOptions& options);
// JSON: always the whole report; text: the "audit log ok" lines, only when verdict() is ok.
void print(const AuditVerifyReport& report, bool json, std::ostream& out = std::cout);

struct AuditReportOptions {
    std::filesystem::path store;
};
struct AuditReportReport {
    audit::VerifyReport verified;  // the report covers the records before the first broken one
    json::Value summary;           // audit_report() of them, with "chain_ok" (and "chain_problem")
};
Result<AuditReportReport> run_audit_report(const AuditReportOptions& options);
void print(const AuditReportReport& report, bool json, std::ostream& out = std::cout);

struct AuditRepairOptions {
    std::filesystem::path store;
};
struct AuditRepairReport {
    bool repaired = false;  // false: nothing to repair, the log verifies
};
Result<AuditRepairReport> run_audit_repair(const AuditRepairOptions& options);
void print(const AuditRepairReport& report, std::ostream& out = std::cout);

}  // namespace sb::coord
