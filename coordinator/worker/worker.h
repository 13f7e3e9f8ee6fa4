#pragma once

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>

#include "common/net/identity.h"
#include "common/net/mdp.h"
#include "common/net/transport.h"
#include "common/util/status.h"

// `coordinator worker`: a transfer worker on any machine that can reach the coordinator. It
// speaks the Majordomo worker protocol (common/net/mdp.h) on the coordinator's CURVE + ZAP socket
// with a key registered under the role worker, runs one transfer at a time on the coordinator's
// TransferService (the same code as the coordinator's own threads, so the bytes are the same),
// and keeps heartbeating while it runs.
//
// Models come from the coordinator by digest and are cached in `cache`/<style>/<version>/ only
// after the checks of bundle_check.h (the digest the job names, the weights' SHA-256 in the
// signed manifest, the site's Ed25519 signature): a model that fails any of them is refused and
// nothing of it is written. A motion is never written to disk: it lives in memory for the job.
namespace sb::coord {

struct WorkerOptions {
    std::string endpoint;                  // tcp://HOST:PORT of the coordinator
    net::SecretIdentity identity;          // this worker's keys (registered with --role worker)
    std::string coordinator_curve_public;  // pinned coordinator CURVE key (Z85)
    std::filesystem::path cache;           // verified models, by style and version
    size_t models_in_memory = 4;           // loaded models kept (TransferService's cache)
    std::chrono::milliseconds heartbeat_interval{1000};  // ms; = the coordinator's (broker.h)
    int liveness = 3;                                    // silent intervals before reconnecting
    std::chrono::milliseconds reconnect_initial{1000};   // first reconnect delay, doubling ...
    std::chrono::milliseconds reconnect_max{32000};      // ... up to this
    net::SocketOptions socket;
    // Called on the worker's thread when it has accepted a transfer job, before it fetches a
    // model or starts the transfer (so a caller knows this worker holds a job). Empty: nothing.
    std::function<void()> on_job;

    Status validate() const;
};

// Serves jobs until `should_stop()` is true (then a running transfer stops at its next diffusion
// step and the worker says DISCONNECT, so the coordinator re-queues the job at once). Errors:
// the cache directory cannot be made; everything on the network is retried with backoff.
Status run_worker(const WorkerOptions& options, const std::function<bool()>& should_stop);

// ---- model cache (exposed for tests) ----------------------------------------------------------
// Where `model` is cached.
std::filesystem::path cached_model_dir(const std::filesystem::path& cache,
                                       const net::mdp::ModelRef& model);
// True when the cached copy's manifest has exactly the digest `model` names.
bool is_cached(const std::filesystem::path& cache, const net::mdp::ModelRef& model);
// Checks the fetched stream (manifest || signature || weights, sizes from `facts`) against the
// digest `wanted` names and the site key in `facts` (bundle::check_bundle), then stores it in the
// cache atomically (replacing an older copy). kPermissionDenied when the digest or signature does
// not match (nothing is written), kInvalidArgument when the bundle is malformed.
Status store_fetched_model(const std::filesystem::path& cache, const net::mdp::ModelRef& wanted,
                           const net::mdp::ModelChunk& facts, std::string_view stream);

}  // namespace sb::coord
