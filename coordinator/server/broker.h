#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <zmq.hpp>

#include "common/audit/audit_log.h"
#include "common/crypto/ed25519.h"
#include "common/net/mdp.h"
#include "common/net/transport.h"
#include "common/util/clock.h"
#include "common/util/json.h"
#include "coordinator/server/transfer_job.h"
#include "coordinator/store/registry.h"

// The coordinator as a Majordomo broker (common/net/mdp.h) for transfer workers: peers of role
// "worker" on the server's ROUTER, authenticated by CURVE + ZAP like every peer.
//
// The broker hands each accepted transfer to the worker that has waited longest, one job per
// worker at a time; with no worker connected the job runs on the coordinator's own threads. It
// stays the only holder of the registry and the audit log: a worker gets the job's motion and
// may fetch only the two models of the job it holds; every job it is sent ("worker-request"),
// every reply ("worker-reply", then the client's "transfer-reply" naming the worker), every
// READY, DISCONNECT and lost worker is recorded. Heartbeats are not recorded (one per second per
// worker would drown the log); they only keep a worker alive.
//
// A worker that stops heartbeating for `liveness` intervals, whose connection closes, or whose
// key is revoked is dropped, and its job goes back to the front of the queue (a transfer is
// deterministic: a retry gives the same bytes) while the job's deadline, fixed when it was
// accepted, has not passed. A worker that has not answered its job by the job's deadline (it
// heartbeats but never replies, or runs too slowly) is dropped with a strike, and the job runs on
// the coordinator's own threads with `worker_grace` more time. A job past its deadline otherwise,
// or whose client disconnected, is answered (or dropped) at once; a late reply is discarded. The
// worker of a job whose client disconnected is told DISCONNECT, so it abandons the job at its next
// diffusion step and connects again.
//
// Every result a worker returns must carry the worker's Ed25519 signature over it (net::
// WorkerResult in statements.h: the job's request record and motion digest, styles, versions
// and the output's digest), checked with the worker's registered key; the receipt carries it.
// A result without one, or with one that does not verify, is refused: the worker is dropped with
// a strike and the job runs on the coordinator's own threads with worker_grace more time.
//
// A signed result is then read as a BVH header before it is sent on (check_returned_motion): it
// must be on the skeleton of the motion sent (the same joints, names and parents), have the
// frames a transfer of that motion yields (at the source model's rate), and be no larger than
// such a motion can be; one that is not is refused the same way.
//
// A random `worker_recheck_share` of the results workers return is not sent: the job runs again
// on the coordinator's own threads (with worker_grace more time), which send their bytes to the
// client and compare them with the worker's (local_transfer.h); a mismatch revokes the worker.
//
// Sources: broker.cpp (workers, dispatch, deadlines), broker_results.cpp (a worker's answer),
// broker_model_service.cpp (the models a worker fetches).
//
// Threading: every method runs on the server's loop thread, the owner of the ROUTER.
namespace sb::coord {

struct BrokerOptions {
    std::chrono::milliseconds heartbeat_interval{1000};  // ms between heartbeats each way
    int liveness = 3;                                    // silent intervals before a worker is dead
    std::chrono::milliseconds transfer_deadline{120000};  // ms from acceptance (limits.h)
    std::chrono::milliseconds worker_grace{30000};        // ms more for a job taken back (limits.h)
    double worker_recheck_share = 0.1;  // worker results re-run on the coordinator (limits.h)
    double max_motion_seconds = 300.0;  // passed on to the worker (limits.h)
    int64_t max_transfer_frames = 9000;
    int max_attempts = 3;  // workers a job may be handed to
};

// Ok when `bvh`, a worker's result for `job`, is a BVH on the skeleton of the job's motion with
// the frames a transfer of it yields at the source model's rate (any, when that is unknown), and
// no larger than such a motion can be written; InvalidArgument saying which (never quoting the
// motion: the message goes into the audit log).
Status check_returned_motion(const TransferJob& job, std::string_view bvh);

class Broker {
public:
    // What the broker needs of the server. Each is called on the loop thread.
    struct Hooks {
        // Appends an audit record (the server's `record`).
        std::function<Result<audit::Receipt>(
            const std::string& peer, std::string kind, uint64_t size, std::string sha256,
            std::string decision, std::string reason, json::Object detail)>
            record;
        // True while `worker` is registered with the role worker and not revoked.
        std::function<bool(const std::string& worker)> worker_allowed;
        // Runs `job` on the coordinator's own threads (no worker is connected).
        std::function<void(TransferJob job)> run_locally;
        // The job got its answer (or was dropped): release the client's share.
        std::function<void(const TransferJob& job)> finished;
        // The registered Ed25519 key of `site`, to send with its model.
        std::function<std::optional<bundle::Ed25519PublicKey>(const std::string& site)> site_key;
        // The coordinator's signed receipt of `job`'s result (receipts.h), for a client that
        // asked for one; `reply_record` is the result's transfer-reply record, `worker` the
        // worker that ran it (named in the receipt with its registered key and
        // `worker_signature`, its signature of the result).
        std::function<Result<net::TransferReceipt>(
            const TransferJob& job, const audit::Receipt& reply_record, std::string_view output,
            const std::string& worker, const std::string& worker_signature)>
            receipt;
    };

    // Heartbeats, liveness and deadlines are read from `clock`, which must outlive the broker.
    Broker(BrokerOptions options, const Registry& registry, Hooks hooks, const util::Clock& clock);

    // The ROUTER every message goes out on; set before any other call.
    void attach(zmq::socket_t* router) { router_ = router; }

    // Workers connected (idle or busy), idle ones, jobs waiting for one.
    bool has_workers() const { return !workers_.empty(); }
    int idle_workers() const { return static_cast<int>(idle_.size()); }
    int waiting() const { return static_cast<int>(queue_.size()); }

    // An accepted, recorded transfer to run on a worker (call only while has_workers()).
    void submit(TransferJob job);
    // A message from a peer of role worker (`peer` is its ZAP identity).
    void on_message(const net::InboundMessage& message, const std::string& peer);
    // The connection `fd` closed: a worker on it is gone.
    void connection_closed(int fd);
    // Heartbeats, dead workers, revoked keys, deadlines and cancelled jobs; call every loop turn.
    void tick();
    // DISCONNECT to every worker; every job not answered yet gets "shutting down".
    void shutdown();

private:
    struct Worker {
        std::string routing_id;
        std::string name;
        int fd = -1;
        std::chrono::steady_clock::time_point expiry;        // dead when silent past this
        std::chrono::steady_clock::time_point heartbeat_at;  // our next heartbeat
        std::optional<uint64_t> job;                         // the ticket it runs
    };
    struct Job {
        TransferJob transfer;
        int attempts = 0;
        std::string worker_routing_id;  // while a worker runs it
        bool answered = false;          // the client has its answer; a late reply is discarded
    };

    void dispatch();
    void send(const std::string& routing_id, const std::vector<std::string>& frames);
    void send_command(const std::string& routing_id, net::mdp::Command command);
    void worker_lost(const std::string& routing_id, const std::string& why, bool disconnect);
    // Drops the worker `routing_id`, whose job is past its deadline, with a strike, and hands the
    // job to the coordinator's own threads with worker_grace more time.
    void take_back(const std::string& routing_id);
    void on_reply(Worker& worker, const net::mdp::WorkerMessage& reply);
    // Refuses the result (`size` bytes, `sha256`) the worker `routing_id` returned for `ticket`
    // for `why`: the worker is dropped with a strike and the job runs on the coordinator's own
    // threads with worker_grace more time.
    void reject_result(const std::string& routing_id, uint64_t ticket, uint64_t size,
                       const std::string& sha256, const std::string& why);
    void serve_model(const Worker* worker, const net::InboundMessage& message,
                     const std::string& peer, const net::mdp::ClientMessage& request);
    // Answers the client of `job` with an error (recorded as a failed transfer-reply).
    void fail(Job& job, const Status& why, const std::string& worker_name);
    void refuse(const net::InboundMessage& message, const std::string& peer,
                const std::string& kind, const Status& why);
    void forget(uint64_t ticket);
    json::Object job_detail(const Job& job) const;
    static std::string model_name(const RegistryEntry& entry);  // "style/version"

    BrokerOptions options_;
    const Registry& registry_;
    Hooks hooks_;
    const util::Clock& clock_;
    zmq::socket_t* router_ = nullptr;
    uint64_t next_ticket_ = 1;
    std::map<std::string, Worker> workers_;   // by routing id
    std::deque<std::string> idle_;            // routing ids, longest waiting first
    std::deque<uint64_t> queue_;              // tickets waiting for a worker
    std::map<uint64_t, Job> jobs_;            // queued, running or answered-but-running
    std::map<std::string, int64_t> strikes_;  // jobs taken back, by worker name
    std::mt19937_64 recheck_rng_{std::random_device{}()};  // which results are re-run
};

}  // namespace sb::coord
