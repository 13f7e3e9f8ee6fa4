#pragma once

#include <filesystem>
#include <string>

#include "common/net/identity.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "coordinator/store/publish_policy.h"

// The coordinator's store: one directory holding everything the coordinator keeps.
//   coordinator.json   config (format, version, defaults for serve)
//   keys/coordinator.key, keys/coordinator.pub   its identity (CURVE for transport, Ed25519 for
//                      signing receipts); peers pin coordinator.pub
//   sites.json         the allowlist (sites and clients, their keys, revocations)
//   styles.json        styles the operator assigned to a site (otherwise the first publisher owns)
//   audit.log          the audit log (common/audit)
//   models/<style>/<version>/   the registry (coordinator/registry.h)
//   uploads/<id>/      uploads in progress, never visible as models
//   serve.lock         held (flock) by the running `coordinator serve`
//   serve.endpoint     the running server's endpoint, one line, written once it accepts
//                      connections (ZAP up, socket bound), removed at clean shutdown
namespace sb::coord {

constexpr int kStoreFormatVersion = 1;

struct StorePaths {
    std::filesystem::path root;

    std::filesystem::path config() const { return root / "coordinator.json"; }
    std::filesystem::path secret_key() const { return root / "keys" / "coordinator.key"; }
    std::filesystem::path public_key() const { return root / "keys" / "coordinator.pub"; }
    std::filesystem::path sites() const { return root / "sites.json"; }
    std::filesystem::path styles() const { return root / "styles.json"; }
    std::filesystem::path audit_log() const { return root / "audit.log"; }
    std::filesystem::path models() const { return root / "models"; }
    std::filesystem::path uploads() const { return root / "uploads"; }
    std::filesystem::path serve_lock() const { return root / "serve.lock"; }
    std::filesystem::path serve_endpoint() const { return root / "serve.endpoint"; }
};

// Defaults for `coordinator serve`, kept in coordinator.json (command-line options override).
struct StoreConfig {
    int workers = 2;                 // transfer worker threads
    int model_cache = 4;             // loaded models kept in memory
    int transfer_queue = 8;          // transfers waiting for a worker before "busy"
    int upload_max_age_hours = 168;  // unfinished uploads older than this are removed at start
    int torch_threads = 1;           // LibTorch intra-op threads per worker
    // Windows of concurrent transfers stacked into one model call (1: each transfer alone on its
    // worker thread; above 1 the workers' transfers step together on one batching thread).
    int transfer_batch = 1;
    int transfer_batch_delay_ms = 2;  // longest a transfer step waits for others to reach theirs
    PublishPolicy publish;            // "max_epsilon", "require_dp", "require_audit"

    Status validate() const;
};

// Creates a store in `root` (which may exist but must not hold a store): keys (0600 secret),
// empty allowlist, empty style assignments, empty audit log, config, models/ and uploads/.
// Returns the coordinator's public identity (its key file is what peers pin).
Result<net::PublicIdentity> init_store(const std::filesystem::path& root,
                                       const StoreConfig& config = {});

// Checks that `root` is a store made by init_store (a clear error otherwise).
Result<StorePaths> open_store(const std::filesystem::path& root);

Result<StoreConfig> read_config(const StorePaths& store);

// Appends an operator action ("sites-add", "sites-revoke", "styles-assign") to the audit log, so
// the log also shows who was allowed in and when. Safe while `serve` runs (the log is locked).
Status record_operator_action(const StorePaths& store, const std::string& kind,
                              const std::string& reason, json::Object detail);

}  // namespace sb::coord
