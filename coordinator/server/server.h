#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/crypto/ed25519.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/util/clock.h"
#include "common/util/status.h"
#include "coordinator/server/broker.h"
#include "coordinator/server/limits.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/store.h"

// `coordinator serve`: the daemon that accepts bundles and transfer requests.
//
// Threads:
//  - the loop thread owns the ROUTER: it authorises every message, answers ping, listings,
//    publish-begin and publish-chunk itself (fast, bounded work) and hands the rest on;
//  - one registry thread validates and commits uploads, one at a time, so versions and style
//    ownership are decided in order;
//  - `workers` transfer threads run transfers, so a slow transfer never blocks a publish or a
//    listing; at most `transfer_queue` more wait, beyond that a transfer is refused as busy;
//  - the ZAP thread (net::ZapHandler) admits only registered, non-revoked keys.
// Replies from the registry and worker threads reach the loop through an inproc PULL socket.
//
// What a peer may do: role "site" may publish-begin/-chunk/-commit (its own styles); role
// "client" may transfer; both may ping and list models. The peer is the ZAP User-Id of its
// connection, never a field of the payload; the allowlist is re-read when it changes, so a
// revocation applies to the next message even on an open connection.
//
// Every inbound message that may change something gets one audit record (accepted or refused,
// with the reason); a transfer result that goes out gets a "transfer-reply" record; handshakes
// refused by ZAP are counted in memory and summarized in one "connect" record per
// limits.refusal_summary_interval (and at shutdown); pings, listings, malformed messages and
// those refused as rate limited (each key has a token bucket, limits.rate_limit_per_second) are
// counted per key and summarized in one "requests" record per key per
// limits.request_summary_interval (and at shutdown).
// The audit log fails closed: a request whose record cannot be written is refused as busy
// ("audit log unavailable") and has no effect; a publish commit is recorded before its version
// becomes visible. A failed transfer is recorded with a fixed code, never the parser's message. The
// audit payload digest is over the message's frames, each prefixed by its length as 8 bytes
// little-endian.
namespace sb::coord {

struct ServerOptions {
    std::filesystem::path store;                // made by `coordinator init`
    std::string bind = "tcp://127.0.0.1:5555";  // port 0 or * picks a free one (see serve.endpoint)
    StoreConfig config;                         // workers, cache, queue (from coordinator.json)
    net::SocketOptions socket;
    std::chrono::milliseconds poll_interval{100};  // how often the loop checks for a stop
    std::chrono::seconds max_clock_skew{600};  // a manifest signed further in the future is refused
    ServerLimits limits;                       // every bound on what peers send
    BrokerOptions broker;                      // transfer workers: heartbeat, liveness
    // Transfers no transfer worker is ever sent, whatever the request asks: those from, to or
    // through (a base) these styles, and those of these clients (`serve --no-workers-for-style`,
    // `--no-workers-for-client`); the coordinator's own threads run them, as if the client had
    // asked coordinator_only.
    std::vector<std::string> no_workers_for_styles;
    std::vector<std::string> no_workers_for_clients;
    // Where every rule that depends on time reads it (deadlines, heartbeats, expiry, summaries,
    // drops); must outlive the server. Tests pass a util::ManualClock and step it.
    const util::Clock* clock = &util::Clock::real();

    Status validate() const;
};

// Runs one transfer: the two models from the registry and a BVH text in, a BVH text out. Called
// from several worker threads at once; must be thread-safe.
using TransferHandler = std::function<Result<std::string>(
    const net::TransferRequest& request, std::string_view bvh, const RegistryEntry& from,
    const RegistryEntry& to, const TransferControl& control)>;

// Validates a staged bundle (manifest.json, manifest.sig, weights.safetensors in `bundle_dir`)
// for `site` with its registered Ed25519 key; returns what the registry records (style, site,
// digests, published_at). Runs on the registry thread.
struct BundleFacts {
    std::string style;
    std::string site;
    int64_t published_at = 0;
    std::string manifest_sha256;
    std::string weights_sha256;
    int64_t weights_bytes = 0;
    std::string privacy;  // the DP guarantee as publish_policy.h describes it ("none": no DP)
    std::string audit;    // the signed audit summary's verdict, as publish_policy.h describes it
    std::string kind = "style";  // "style", "base" or "adapter" (model/manifest.h ModelKind)
    std::string base;            // an adapter's base (its name), else empty
    std::string base_sha256;     // an adapter's base's content digest; a base's own; else empty
};
using BundleValidator = std::function<Result<BundleFacts>(
    const std::filesystem::path& bundle_dir, const std::string& site,
    const bundle::Ed25519PublicKey& site_key)>;

class Server {
public:
    // Opens the store: takes serve.lock (one server per store), repairs a torn audit tail (with a
    // record), refuses a broken audit chain, records models the audit log does not know (a crash
    // between the registry rename and the audit append), removes stale uploads.
    static Result<std::unique_ptr<Server>> open(const ServerOptions& options,
                                                BundleValidator validate_bundle,
                                                TransferHandler run_transfer);
    ~Server();
    Server(const Server&) = delete;
    Server& operator=(const Server&) = delete;

    // Starts ZAP (refusing to go on without it), binds, writes store/serve.endpoint, calls
    // `on_listening` with the bound endpoint, and serves until `should_stop()` is true; then stops
    // taking work, lets running jobs finish and closes every socket with a finite linger.
    Status run(const std::function<bool()>& should_stop,
               const std::function<void(const std::string& endpoint)>& on_listening);

private:
    struct Impl;
    explicit Server(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
};

}  // namespace sb::coord
