#pragma once

#include <atomic>
#include <climits>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "common/util/status.h"
#include "coordinator/server/replies.h"
#include "coordinator/server/transfer_job.h"

// The server's work that runs off the loop thread, and the threads that run it:
//  - publish commits, run one at a time by the registry thread (so versions and style
//    ownership are decided in order);
//  - transfers run by the coordinator's own `workers` threads when no worker process is
//    connected (broker.h hands them back here when its workers go);
//  - each client's share (transfers running or waiting), and the cancellation flag of every
//    transfer by its client's connection.
// A thread's reply goes to the loop thread through its inproc PULL socket (replies.h).
//
// Thread-safe. Only the loop thread queues work, so what it reads with load() holds until it
// queues (the other threads only take work away).
namespace sb::coord {

// A publish-commit the loop accepted for the registry thread.
struct CommitJob {
    std::string routing_id;
    uint64_t request_id = 0;
    std::string peer;
    std::string upload;
    uint64_t message_bytes = 0;
    std::string message_sha256;
};

class JobQueues {
public:
    using CommitWork = std::function<Outgoing(const CommitJob& job)>;
    using TransferWork = std::function<Outgoing(const TransferJob& job)>;

    JobQueues() = default;
    ~JobQueues();
    JobQueues(const JobQueues&) = delete;
    JobQueues& operator=(const JobQueues&) = delete;

    // ---- commits ----
    // Queues `job` for the registry thread: Unavailable once stopping or when
    // max_queued_commits wait already, InvalidArgument when its upload is already queued or
    // being committed.
    Status queue_commit(CommitJob job);
    // The bound on commits waiting (ServerLimits::max_queued_commits); unbounded unless set.
    void set_max_queued_commits(int commits) { max_queued_commits_ = commits; }
    // `upload` is queued or being committed (no more chunks for it).
    bool committing(const std::string& upload) const;
    // Some upload is (the staging area is not swept meanwhile).
    bool any_committing() const;

    // ---- transfers ----
    struct TransferLoad {
        bool stopping = false;
        int client_share = 0;    // the client's transfers running or waiting
        double client_cost = 0;  // their estimated cost together (TransferJob::cost)
        int waiting = 0;         // transfers queued for the coordinator's own threads
        int running = 0;         // transfers those threads run
    };
    TransferLoad load(const std::string& client) const;
    // A transfer was accepted: it counts in its client's share, and its connection closing sets
    // its cancellation flag, until release_transfer().
    void accept_transfer(const TransferJob& job);
    // Queues an accepted transfer for the coordinator's own threads: at the back, or at the
    // front (one a lost worker hands back, broker.h).
    void queue_transfer(TransferJob job);
    void queue_transfer_first(TransferJob job);
    // A transfer got its answer (or was dropped): its share and its flag go.
    void release_transfer(const TransferJob& job);
    // Connection `fd` closed: cancels its transfers (a running one stops at its next diffusion
    // step, a queued one never starts).
    void cancel_connection(int fd);

    // ---- threads ----
    // Starts the registry thread and `workers` transfer threads, each pushing its replies to
    // `replies_endpoint` (linger `linger_ms`).
    void start(zmq::context_t& context, const std::string& replies_endpoint, int linger_ms,
               int workers, CommitWork commit, TransferWork transfer);
    // Takes no more work: the transfers still waiting are released and returned (to be
    // answered by the caller); queued commits still run.
    std::deque<TransferJob> stop();
    // Threads still running: 0 once the last queued commit and every running transfer ended.
    int threads_alive() const { return threads_alive_.load(); }
    // Stops (if not yet) and joins every thread.
    void join();

private:
    void registry_thread(zmq::context_t& context, const std::string& endpoint, int linger_ms);
    void worker_thread(zmq::context_t& context, const std::string& endpoint, int linger_ms);
    void release_locked(const TransferJob& job);

    CommitWork commit_;
    TransferWork transfer_;
    mutable std::mutex mutex_;
    std::condition_variable cv_;
    std::deque<CommitJob> commits_;
    std::deque<TransferJob> transfers_;
    std::set<std::string> committing_;  // uploads queued or being committed
    int max_queued_commits_ = INT_MAX;  // commits waiting (not the one being committed)
    int transfers_running_ = 0;
    std::map<std::string, int> client_transfers_;  // running or queued, per client
    std::map<std::string, double> client_cost_;    // their estimated cost, per client
    // The cancellation flag of every queued or running transfer, by its client's connection.
    std::multimap<int, std::shared_ptr<std::atomic<bool>>> connection_jobs_;
    bool stopping_ = false;
    std::atomic<int> threads_alive_{0};
    std::vector<std::thread> threads_;
};

}  // namespace sb::coord
