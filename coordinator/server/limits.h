#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>

#include "common/motion/motion_size.h"
#include "common/net/protocol.h"
#include "common/util/status.h"

// Every bound `coordinator serve` enforces on what peers send, in one place, each with its unit
// and default (docs/security.md lists the same). The wire protocol's own limits
// (header and payload bytes, name lengths) are in common/net/protocol.h; these are the server's.
// Each limit, when hit, gets a refusal that names it.
namespace sb::coord {

struct ServerLimits {
    // ---- connections ----
    // Bytes of one inbound message (all its frames). libzmq hands a multipart message over only
    // once its last frame has arrived, so this is checked as the frames are read: frames past it
    // are dropped without being copied, the message is refused and the sender's TCP connection
    // is shut down.
    uint64_t max_message_bytes = net::kMaxMessageBytes;  // bytes
    // Bytes one connection may have sent that libzmq has not handed over as whole messages: a
    // message still arriving (which libzmq buffers frame by frame, at most ZMQ_MAXMSGSIZE each,
    // and delivers only once complete) plus whole ones not read yet. Measured from the kernel's
    // count of bytes received on the connection (TCP_INFO) against the messages delivered, at
    // every loop turn (every 10 ms while a connection has a message arriving); beyond it the
    // connection is shut down before the rest of its message arrives. Room for one whole
    // message being read and one arriving.
    uint64_t max_unread_bytes = 2 * net::kMaxMessageBytes;  // bytes
    // The same over all connections together (strangers' connections in their handshake count
    // too): beyond it the connections holding the most are shut down until the rest fit.
    uint64_t max_unread_bytes_total = 256ull << 20;  // bytes (256 MiB)
    // Open connections one key may have, counted from the moment ZAP admits the handshake
    // (connection_ledger.h): a further handshake of that key is refused for now (ZAP status
    // 500; the client says max_connections_per_key).
    int max_connections_per_key = 4;  // connections
    // An accepted connection that has delivered no whole message this long after it was
    // accepted is shut down (so a handshake that never sends stops counting against its key).
    std::chrono::milliseconds first_message_timeout{60000};  // ms
    // Handshakes refused by ZAP are counted in memory and written as one audit record per interval.
    std::chrono::milliseconds refusal_summary_interval{60000};  // ms

    // ---- requests ----
    // Each registered key (all its connections together) has a token bucket: it holds at most
    // rate_limit_burst messages and refills at rate_limit_per_second. A message that finds it
    // empty is refused "rate limited" before anything else is done for it (no record of its
    // own: it is counted in the key's summary). Transfer workers' messages are not counted.
    double rate_limit_per_second = 100.0;  // messages per second, per key
    int rate_limit_burst = 1000;           // messages
    // Pings, listings, malformed messages and rate-limited ones (requests that change nothing)
    // are counted in memory per key and written as one "requests" audit record per key per
    // interval (and at shutdown), not one fsynced record each.
    std::chrono::milliseconds request_summary_interval{60000};  // ms

    // ---- transfers ----
    // Both checked on the server's loop from the BVH header and a count of its frame lines
    // (motion::read_bvh_header; check_motion_limits), before the request is queued, its motion
    // parsed or any model loaded; a worker checks again before it parses.
    // Length of the motion sent: its frame lines times its frame time.
    double max_motion_seconds = 300.0;  // seconds
    // Frames after resampling to the models' frame rate (the source model's manifest; an 8 MiB
    // BVH at 1 fps would otherwise become ~1.8 M frames at 30 fps).
    int64_t max_transfer_frames = 9000;  // frames (5 min at 30 fps)
    // Wall-clock time one transfer may run on a worker; checked at every diffusion step.
    std::chrono::milliseconds transfer_deadline{120000};  // ms
    // A job a transfer worker has not answered by its deadline is taken back (the worker is
    // dropped with a strike) and runs on the coordinator's own threads with this much more time,
    // so a worker that heartbeats but never replies cannot hold it; 0: it fails at the deadline.
    std::chrono::milliseconds worker_grace{30000};  // ms
    // Share of transfer workers' results the coordinator re-runs on its own threads before
    // answering (chosen at random, so a worker cannot tell which): a transfer is deterministic,
    // so the bytes must be the worker's exactly; if not, the client gets the coordinator's, the
    // mismatch is recorded ("worker-check") and the worker's key revoked. In [0, 1].
    double worker_recheck_share = 0.1;  // share of worker results
    // Transfers of one client running or waiting at once (its share of workers and queue).
    int max_transfers_per_client = 2;  // transfers
    // Estimated cost (transfer_cost.h: steps x windows x rows x parameters / 1e9) of one
    // client's transfers running or waiting at once, checked before a transfer is queued: a
    // transfer over it alone is refused, one that fits only later is refused as busy. A maximum
    // transfer between two small-preset models (1000 steps, 9000 frames, path guidance) is about
    // 108,000, refused alone: one thread would need about half an hour for it, far past
    // transfer_deadline; a 100-step transfer of a 10 s motion is about 361 (docs/security.md).
    int64_t max_cost_per_client = 100000;  // cost units (1e9 parameter-rows)

    // ---- staging ----
    // How often unfinished uploads older than upload_max_age_hours (coordinator.json, default
    // 168) are removed while serving, besides at start. One unfinished upload per site at a time.
    std::chrono::milliseconds upload_sweep_interval{600000};  // ms
    // Declared bytes of all unfinished uploads together (every site's); a publish-begin that
    // would pass it is refused as busy until others finish or expire.
    uint64_t max_staging_bytes = 8ull << 30;  // bytes (8 GiB)
    // Publish commits waiting for the registry thread. A commit is queued only once its upload
    // is staged complete (else it is refused on the loop, naming the upload); beyond this bound
    // it is refused as busy.
    int max_queued_commits = 16;  // commits

    // ---- registry ----
    // Versions one site may have in the registry (withdrawn ones count: they stay on disk);
    // beyond it its publish-begin (and a commit) is refused naming max_versions_per_site.
    int max_versions_per_site = 1000;  // versions
    // Weights bytes of all one site's versions in the registry (withdrawn ones count) together
    // with the upload's; beyond it the publish-begin (and a commit) is refused naming
    // max_bytes_per_site.
    uint64_t max_bytes_per_site = 64ull << 30;  // bytes (64 GiB)

    Status validate() const;
};

// What the server asks of a running transfer: the limits to refuse a motion by before any model
// runs, and `interrupted`, to call at every diffusion step - once it returns an error (the client
// disconnected: kCancelled; the deadline passed: kTimeout) the transfer stops with that error.
// Refuses a motion over max_motion_seconds or, once resampled to `model_fps` (the source model's
// frame rate; 0 = not known yet, that check is skipped), over max_transfer_frames, from what
// motion::read_bvh_header read: nothing of it parsed, no model loaded. InvalidArgument naming
// the limit, with numbers only (the message may be recorded: no text of the client's motion).
Status check_motion_limits(const motion::BvhHeader& header, double model_fps,
                           double max_motion_seconds, int64_t max_transfer_frames);

// What one site holds in the registry (RegistryIndex::site_usage).
struct SiteUsage {
    int64_t versions = 0;  // withdrawn ones included
    uint64_t weights_bytes = 0;
};
// Refuses one more version of `adding_bytes` weights bytes from `site` when it would pass
// max_versions_per_site or max_bytes_per_site: PermissionDenied naming the quota.
Status check_site_quota(const std::string& site, const SiteUsage& usage, uint64_t adding_bytes,
                        const ServerLimits& limits);

struct TransferControl {
    double max_motion_seconds = ServerLimits{}.max_motion_seconds;     // seconds
    int64_t max_transfer_frames = ServerLimits{}.max_transfer_frames;  // frames after resampling
    std::function<Status()> interrupted;                               // empty = never
};

}  // namespace sb::coord
