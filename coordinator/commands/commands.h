#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "coordinator/server/server.h"
#include "coordinator/store/expectation.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"
#include "coordinator/worker/worker.h"

// The coordinator subcommands. Each `x_command` takes the words after its name and returns an
// exit code (0 ok, 1 runtime error, 2 usage error; see sb::cli): it parses the words into an
// XOptions, calls run_x (the work, no printing) and prints the XReport with print(). Tests call
// run_x in process. An XOptions' validate() is the command's usage check (exit 2); run_x checks
// it too, then fails with the runtime error (exit 1) a command would print. The daemons (serve,
// worker) run until a stop is requested and print as they go; their run_x returns when they stop.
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
// worker --connect tcp://HOST:PORT --key FILE --coordinator-key FILE: runs transfers for a
// coordinator.
int worker_command(const std::vector<std::string>& args);
// The same command with WorkerCommandOptions::on_job set, for a program that embeds the worker
// (the kill test's worker, tests/coordinator/workers/pausing_worker_main.cpp, stops itself there).
int worker_command_with(const std::vector<std::string>& args, std::function<void()> on_job);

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

// ---- audit head ------------------------------------------------------------------------------
struct AuditHeadCommandOptions {
    std::string endpoint;                   // tcp://HOST:PORT of a running coordinator
    std::filesystem::path key;              // this site's or client's secret key file
    std::filesystem::path coordinator_key;  // the coordinator's public key file, pinned
    std::filesystem::path out;              // where the head is saved (JSON, replaced atomically)
    std::chrono::seconds timeout{10};       // how long to wait for the answer

    // The usage check of audit head: --connect is tcp://HOST:PORT.
    Status validate() const;
};
struct AuditHeadReport {
    net::AuditHead head;        // signed by the pinned coordinator key (checked)
    std::filesystem::path out;  // where it was saved
};
// Errors: the usage error of validate(); unreadable keys; no answer within the timeout; a head
// not signed by the pinned key; an unwritable --out.
Result<AuditHeadReport> run_audit_head(const AuditHeadCommandOptions& options);
void print(const AuditHeadReport& report, std::ostream& out = std::cout);

// ---- serve -----------------------------------------------------------------------------------
// What `coordinator serve` takes from its flags; the rest comes from the store's coordinator.json.
struct ServeOptions {
    std::filesystem::path store;              // made by `coordinator init`
    std::string bind = ServerOptions{}.bind;  // where to listen; port 0 picks a free one
    int workers = 0;                          // transfer threads; 0: coordinator.json's
    int model_cache = 0;                      // loaded models kept; 0: coordinator.json's
    int transfer_queue = -1;                  // transfers waiting beyond the workers; -1: json's
    int torch_threads = 0;                    // LibTorch intra-op threads; 0: json's
    int transfer_batch = 0;                   // windows per batched model call; 0: json's
    std::chrono::milliseconds heartbeat_interval =  // with transfer workers
        BrokerOptions{}.heartbeat_interval;
    // Share of worker results re-run on the coordinator and compared (ServerLimits').
    double worker_recheck_share = ServerLimits{}.worker_recheck_share;
    // Time a job taken back from a hung worker gets on the coordinator (ServerLimits').
    std::chrono::milliseconds worker_grace = ServerLimits{}.worker_grace;
    std::vector<std::string> no_workers_for_styles;   // ServerOptions' (server.h)
    std::vector<std::string> no_workers_for_clients;  // ServerOptions' (server.h)

    // The usage check of serve: --bind is tcp://HOST:PORT.
    Status validate() const;
};
// Opens the store and serves until `stop_requested()` is true; calls `on_listening(endpoint)` once
// it accepts (the endpoint is also written to STORE/serve.endpoint). Sets LibTorch's thread count.
// Errors: the usage error of validate(); a missing store or invalid coordinator.json; a bind that
// fails; a store another serve holds.
Status run_serve(const ServeOptions& options, const std::function<bool()>& stop_requested,
                 const std::function<void(const std::string& endpoint)>& on_listening);

// ---- worker ----------------------------------------------------------------------------------
struct WorkerCommandOptions {
    std::string endpoint;                           // tcp://HOST:PORT of the coordinator
    std::filesystem::path key;                      // this worker's secret key file (role worker)
    std::filesystem::path coordinator_key;          // the coordinator's public key file, pinned
    std::filesystem::path cache = "worker-cache";   // verified models, by style and version
    int threads = 1;                                // LibTorch intra-op threads per transfer
    std::chrono::milliseconds heartbeat_interval =  // must match the coordinator's
        WorkerOptions{}.heartbeat_interval;
    std::function<void()> on_job;  // WorkerOptions::on_job: a job accepted, not yet worked on

    // The usage checks of worker (WorkerOptions::validate without the keys).
    Status validate() const;
};
// Reads the keys and serves jobs until `should_stop()` is true (worker.h's run_worker). Sets
// LibTorch's thread count. Errors: the usage errors of validate(); unreadable keys; a cache
// directory that cannot be made.
Status run_worker(const WorkerCommandOptions& options, const std::function<bool()>& should_stop);

}  // namespace sb::coord
