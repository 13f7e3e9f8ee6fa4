#include "coordinator/server/job_queue.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <utility>

namespace sb::coord {

JobQueues::~JobQueues() { join(); }

Status JobQueues::queue_commit(CommitJob job) {
    std::lock_guard guard(mutex_);
    if (stopping_) {
        return Status::unavailable("the coordinator is shutting down; commit again later");
    }
    if (committing_.count(job.upload) != 0) {
        return Status::invalid_argument("upload " + job.upload + " is already being committed");
    }
    if (commits_.size() >= static_cast<size_t>(max_queued_commits_)) {
        return Status::unavailable(std::to_string(commits_.size()) +
                                   " publish commits wait for the registry (max_queued_commits = " +
                                   std::to_string(max_queued_commits_) + "); commit again later");
    }
    committing_.insert(job.upload);
    commits_.push_back(std::move(job));
    cv_.notify_all();
    return {};
}

bool JobQueues::committing(const std::string& upload) const {
    std::lock_guard guard(mutex_);
    return committing_.count(upload) != 0;
}

bool JobQueues::any_committing() const {
    std::lock_guard guard(mutex_);
    return !committing_.empty();
}

JobQueues::TransferLoad JobQueues::load(const std::string& client) const {
    std::lock_guard guard(mutex_);
    TransferLoad load;
    load.stopping = stopping_;
    auto share = client_transfers_.find(client);
    load.client_share = share != client_transfers_.end() ? share->second : 0;
    auto cost = client_cost_.find(client);
    load.client_cost = cost != client_cost_.end() ? cost->second : 0.0;
    load.waiting = static_cast<int>(transfers_.size());
    load.running = transfers_running_;
    return load;
}

void JobQueues::accept_transfer(const TransferJob& job) {
    std::lock_guard guard(mutex_);
    if (job.source_fd >= 0) connection_jobs_.emplace(job.source_fd, job.cancelled);
    ++client_transfers_[job.peer];
    client_cost_[job.peer] += job.cost;
}

void JobQueues::queue_transfer(TransferJob job) {
    std::lock_guard guard(mutex_);
    transfers_.push_back(std::move(job));
    cv_.notify_all();
}

void JobQueues::queue_transfer_first(TransferJob job) {
    std::lock_guard guard(mutex_);
    transfers_.push_front(std::move(job));
    cv_.notify_all();
}

void JobQueues::release_transfer(const TransferJob& job) {
    std::lock_guard guard(mutex_);
    release_locked(job);
}

void JobQueues::release_locked(const TransferJob& job) {
    auto share = client_transfers_.find(job.peer);
    if (share != client_transfers_.end() && --share->second <= 0) {
        client_transfers_.erase(share);
        client_cost_.erase(job.peer);  // no rounding left behind
    } else if (auto cost = client_cost_.find(job.peer); cost != client_cost_.end()) {
        cost->second = std::max(0.0, cost->second - job.cost);
    }
    auto [begin, end] = connection_jobs_.equal_range(job.source_fd);
    for (auto it = begin; it != end; ++it) {
        if (it->second == job.cancelled) {
            connection_jobs_.erase(it);
            break;
        }
    }
}

void JobQueues::cancel_connection(int fd) {
    std::lock_guard guard(mutex_);
    auto [begin, end] = connection_jobs_.equal_range(fd);
    for (auto it = begin; it != end; ++it) it->second->store(true);
    connection_jobs_.erase(begin, end);
}

void JobQueues::start(zmq::context_t& context, const std::string& replies_endpoint, int linger_ms,
                      int workers, CommitWork commit, TransferWork transfer) {
    commit_ = std::move(commit);
    transfer_ = std::move(transfer);
    threads_alive_ = 1 + workers;
    threads_.emplace_back([this, &context, replies_endpoint, linger_ms] {
        registry_thread(context, replies_endpoint, linger_ms);
    });
    for (int i = 0; i < workers; ++i) {
        threads_.emplace_back([this, &context, replies_endpoint, linger_ms] {
            worker_thread(context, replies_endpoint, linger_ms);
        });
    }
}

std::deque<TransferJob> JobQueues::stop() {
    std::deque<TransferJob> dropped;
    {
        std::lock_guard guard(mutex_);
        stopping_ = true;
        dropped.swap(transfers_);
        for (const TransferJob& job : dropped) release_locked(job);
    }
    cv_.notify_all();
    return dropped;
}

void JobQueues::join() {
    {
        std::lock_guard guard(mutex_);
        stopping_ = true;
    }
    cv_.notify_all();
    for (std::thread& t : threads_) t.join();
    threads_.clear();
}

void JobQueues::registry_thread(zmq::context_t& context, const std::string& endpoint,
                                int linger_ms) {
    zmq::socket_t out(context, zmq::socket_type::push);
    out.set(zmq::sockopt::linger, linger_ms);
    out.connect(endpoint);
    while (true) {
        CommitJob job;
        {
            std::unique_lock guard(mutex_);
            cv_.wait(guard, [&] { return stopping_ || !commits_.empty(); });
            if (commits_.empty()) break;  // stopping and nothing left
            job = std::move(commits_.front());
            commits_.pop_front();
        }
        Outgoing reply;
        try {
            reply = commit_(job);
        } catch (const std::exception& e) {
            spdlog::error("commit of {} failed: {}", job.upload, e.what());
            reply =
                Outgoing{job.routing_id, error_frames(job.request_id, Status::internal(e.what()))};
        }
        {
            std::lock_guard guard(mutex_);
            committing_.erase(job.upload);
        }
        push_outgoing(out, reply);
    }
    --threads_alive_;
}

void JobQueues::worker_thread(zmq::context_t& context, const std::string& endpoint, int linger_ms) {
    zmq::socket_t out(context, zmq::socket_type::push);
    out.set(zmq::sockopt::linger, linger_ms);
    out.connect(endpoint);
    while (true) {
        TransferJob job;
        {
            std::unique_lock guard(mutex_);
            cv_.wait(guard, [&] { return stopping_ || !transfers_.empty(); });
            if (stopping_) break;  // queued transfers are refused by the loop at shutdown
            job = std::move(transfers_.front());
            transfers_.pop_front();
            ++transfers_running_;
        }
        Outgoing reply = transfer_(job);
        {
            std::lock_guard guard(mutex_);
            --transfers_running_;
            release_locked(job);
        }
        push_outgoing(out, reply);
    }
    --threads_alive_;
}

}  // namespace sb::coord
