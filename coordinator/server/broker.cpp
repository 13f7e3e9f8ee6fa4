#include "coordinator/server/broker.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <vector>

#include "common/util/digest.h"
#include "coordinator/server/replies.h"

namespace sb::coord {

namespace mdp = net::mdp;
using Clock = util::Clock;

namespace {

mdp::ModelRef model_ref(const RegistryEntry& entry) {
    return mdp::ModelRef{entry.style, entry.version, entry.manifest_sha256};
}

}  // namespace

std::string Broker::model_name(const RegistryEntry& entry) {
    return entry.style + "/" + std::to_string(entry.version);
}

Broker::Broker(BrokerOptions options, const Registry& registry, Hooks hooks,
               const util::Clock& clock)
    : options_(options), registry_(registry), hooks_(std::move(hooks)), clock_(clock) {}

void Broker::send(const std::string& routing_id, const std::vector<std::string>& frames) {
    net::send_to(*router_, routing_id, frames);
}

void Broker::send_command(const std::string& routing_id, mdp::Command command) {
    send(routing_id, mdp::encode(mdp::WorkerMessage{command, "", "", {}}));
}

json::Object Broker::job_detail(const Job& job) const {
    json::Object detail;
    detail["client"] = job.transfer.peer;
    detail["from"] = model_name(job.transfer.from);
    detail["to"] = model_name(job.transfer.to);
    detail["request_seq"] = job.transfer.audit_seq;
    return detail;
}

void Broker::submit(TransferJob job) {
    if (job.deadline == Clock::time_point{})
        job.deadline = clock_.now() + options_.transfer_deadline;
    const uint64_t ticket = next_ticket_++;
    Job queued;
    queued.transfer = std::move(job);
    jobs_.emplace(ticket, std::move(queued));
    queue_.push_back(ticket);
    dispatch();
}

void Broker::forget(uint64_t ticket) {
    queue_.erase(std::remove(queue_.begin(), queue_.end(), ticket), queue_.end());
    jobs_.erase(ticket);
}

void Broker::fail(Job& job, const Status& why, const std::string& worker_name) {
    if (job.answered) return;
    job.answered = true;
    json::Object detail = job_detail(job);
    detail["error"] = std::string(status_code_name(why.code()));
    if (!worker_name.empty()) detail["worker"] = worker_name;
    // A fixed code in the log, never a message that could quote the client's motion.
    (void)hooks_.record(job.transfer.peer, "transfer-reply", 0, "", "failed",
                        "transfer failed: " + std::string(status_code_name(why.code())), detail);
    send(job.transfer.routing_id, error_frames(job.transfer.request_id, why));
    hooks_.finished(job.transfer);
}

void Broker::refuse(const net::InboundMessage& message, const std::string& peer,
                    const std::string& kind, const Status& why) {
    (void)hooks_.record(peer, kind, message.total_bytes, message.sha256, "refused", why.message(),
                        {});
    spdlog::warn("worker '{}': {}", peer, why.message());
}

void Broker::dispatch() {
    while (!queue_.empty()) {
        if (workers_.empty()) {
            // No worker left: the coordinator's own threads take the job, deadline kept.
            const uint64_t ticket = queue_.front();
            queue_.pop_front();
            TransferJob transfer = std::move(jobs_.at(ticket).transfer);
            jobs_.erase(ticket);
            hooks_.run_locally(std::move(transfer));
            continue;
        }
        if (idle_.empty()) return;
        const std::string routing_id = idle_.front();
        idle_.pop_front();
        auto found = workers_.find(routing_id);
        if (found == workers_.end() || found->second.job) continue;
        Worker& worker = found->second;
        if (!hooks_.worker_allowed(worker.name)) {
            worker_lost(routing_id, "its key is no longer registered as a worker (revoked?)", true);
            continue;
        }
        const uint64_t ticket = queue_.front();
        Job& job = jobs_.at(ticket);
        const auto now = clock_.now();
        if (job.transfer.deadline <= now) {
            queue_.pop_front();
            idle_.push_front(routing_id);
            fail(job, Status::timeout("the transfer waited past its deadline; try again later"),
                 "");
            forget(ticket);
            continue;
        }
        mdp::JobHeader header;
        header.from = model_ref(job.transfer.from);
        header.to = model_ref(job.transfer.to);
        for (const RegistryEntry& base : job.transfer.bases)
            header.bases.push_back(model_ref(base));
        header.deadline_ms =
            std::chrono::duration_cast<std::chrono::milliseconds>(job.transfer.deadline - now)
                .count();
        header.max_motion_seconds = options_.max_motion_seconds;
        header.max_transfer_frames = options_.max_transfer_frames;
        header.request_seq = job.transfer.audit_seq;
        net::Request request;
        request.id = job.transfer.request_id;
        request.body = job.transfer.request;
        request.payload = job.transfer.bvh;
        std::vector<std::string> inner = net::encode_request(request);
        const std::string header_bytes = mdp::encode_job_header(header);
        mdp::WorkerMessage message{
            mdp::Command::kRequest, "", std::to_string(ticket), {header_bytes, inner[0], inner[1]}};
        json::Object detail = job_detail(job);
        detail["attempt"] = static_cast<int64_t>(job.attempts + 1);
        Result<audit::Receipt> recorded =
            hooks_.record(worker.name, "worker-request", job.transfer.bvh.size(),
                          util::sha256_hex(job.transfer.bvh), "sent", "", detail);
        queue_.pop_front();
        if (!recorded.ok()) {
            idle_.push_front(routing_id);
            fail(job, Status::unavailable("audit log unavailable"), "");
            forget(ticket);
            continue;
        }
        send(routing_id, mdp::encode(message));
        ++job.attempts;
        job.worker_routing_id = routing_id;
        worker.job = ticket;
        worker.heartbeat_at = now + options_.heartbeat_interval;
        spdlog::info("broker: transfer {} -> {} (request {}) to worker '{}'",
                     model_name(job.transfer.from), model_name(job.transfer.to),
                     job.transfer.audit_seq, worker.name);
    }
}

void Broker::worker_lost(const std::string& routing_id, const std::string& why, bool disconnect) {
    auto found = workers_.find(routing_id);
    if (found == workers_.end()) return;
    Worker worker = found->second;
    workers_.erase(found);
    idle_.erase(std::remove(idle_.begin(), idle_.end(), routing_id), idle_.end());
    if (disconnect) send_command(routing_id, mdp::Command::kDisconnect);
    json::Object detail;
    detail["worker"] = worker.name;
    std::string outcome = "no job";
    if (worker.job) {
        const uint64_t ticket = *worker.job;
        Job& job = jobs_.at(ticket);
        job.worker_routing_id.clear();
        detail["request_seq"] = job.transfer.audit_seq;
        if (job.answered) {
            outcome = "its job was already answered";
            forget(ticket);
        } else if (job.attempts >= options_.max_attempts) {
            outcome =
                "its job failed: " + std::to_string(job.attempts) + " workers were lost running it";
            fail(job,
                 Status::internal("the transfer was handed to " + std::to_string(job.attempts) +
                                  " workers and each was lost; try again later"),
                 worker.name);
            forget(ticket);
        } else if (job.transfer.deadline <= clock_.now()) {
            outcome = "its job is past its deadline";
            fail(job, Status::timeout("the transfer ran past its deadline (its worker was lost)"),
                 worker.name);
            forget(ticket);
        } else {
            outcome = "its job is queued again";
            detail["requeued"] = true;
            queue_.push_front(ticket);
        }
    }
    (void)hooks_.record(worker.name, "worker-lost", 0, "", "failed", why + "; " + outcome, detail);
    spdlog::warn("broker: worker '{}' lost ({}); {}", worker.name, why, outcome);
    dispatch();
}

void Broker::take_back(const std::string& routing_id) {
    auto found = workers_.find(routing_id);
    if (found == workers_.end() || !found->second.job) return;
    const Worker worker = found->second;
    workers_.erase(found);
    idle_.erase(std::remove(idle_.begin(), idle_.end(), routing_id), idle_.end());
    send_command(routing_id, mdp::Command::kDisconnect);
    const uint64_t ticket = *worker.job;
    Job& job = jobs_.at(ticket);
    const int64_t strikes = ++strikes_[worker.name];
    json::Object detail = job_detail(job);
    detail["worker"] = worker.name;
    detail["strikes"] = strikes;
    detail["taken_back"] = true;
    const std::string grace = std::to_string(options_.worker_grace.count());
    (void)hooks_.record(worker.name, "worker-lost", 0, "", "failed",
                        "no reply by its job's deadline (strike " + std::to_string(strikes) +
                            "); the job runs on the coordinator with worker_grace = " + grace +
                            " ms more",
                        detail);
    spdlog::warn(
        "broker: worker '{}' did not answer request {} by its deadline (strike {}); "
        "running it here with {} ms more",
        worker.name, job.transfer.audit_seq, strikes, grace);
    TransferJob transfer = std::move(job.transfer);
    transfer.deadline += options_.worker_grace;
    jobs_.erase(ticket);
    hooks_.run_locally(std::move(transfer));
}

void Broker::connection_closed(int fd) {
    if (fd < 0) return;
    std::vector<std::string> gone;
    for (const auto& [routing_id, worker] : workers_) {
        if (worker.fd == fd) gone.push_back(routing_id);
    }
    for (const std::string& routing_id : gone) {
        worker_lost(routing_id, "its connection closed", false);
    }
}

void Broker::on_message(const net::InboundMessage& message, const std::string& peer) {
    const auto now = clock_.now();
    auto known = workers_.find(message.routing_id);
    if (message.truncated()) {
        refuse(message, peer, "malformed",
               Status::invalid_argument("worker message of " + std::to_string(message.frame_count) +
                                        " frames and " + std::to_string(message.total_bytes) +
                                        " bytes is over the limits"));
        if (known != workers_.end())
            worker_lost(message.routing_id, "it sent a message over the limits", true);
        return;
    }
    std::vector<std::string_view> views = message.views();
    Result<mdp::Message> decoded = mdp::decode(views);
    if (!decoded.ok()) {
        refuse(message, peer, "malformed", decoded.status());
        if (known != workers_.end()) {
            worker_lost(message.routing_id, "it sent a malformed message", true);
        } else {
            send_command(message.routing_id, mdp::Command::kDisconnect);
        }
        return;
    }
    if (known != workers_.end()) {
        known->second.expiry = now + options_.heartbeat_interval * options_.liveness;
    }
    if (auto* client = std::get_if<mdp::ClientMessage>(&*decoded)) {
        serve_model(known != workers_.end() ? &known->second : nullptr, message, peer, *client);
        return;
    }
    const mdp::WorkerMessage& command = std::get<mdp::WorkerMessage>(*decoded);
    switch (command.command) {
        case mdp::Command::kReady: {
            if (known != workers_.end()) {
                refuse(message, peer, "worker-ready", Status::invalid_argument("READY sent twice"));
                worker_lost(message.routing_id, "it sent READY twice", true);
                return;
            }
            if (command.service != mdp::kTransferService) {
                refuse(message, peer, "worker-ready",
                       Status::not_found("no service " + net::quote_untrusted(command.service) +
                                         " (this broker has " + std::string(mdp::kTransferService) +
                                         ")"));
                send_command(message.routing_id, mdp::Command::kDisconnect);
                return;
            }
            json::Object detail;
            detail["service"] = command.service;
            if (!hooks_
                     .record(peer, "worker-ready", message.total_bytes, message.sha256, "accepted",
                             "", detail)
                     .ok()) {
                send_command(message.routing_id, mdp::Command::kDisconnect);
                return;
            }
            Worker worker;
            worker.routing_id = message.routing_id;
            worker.name = peer;
            worker.fd = message.source_fd;
            worker.expiry = now + options_.heartbeat_interval * options_.liveness;
            worker.heartbeat_at = now + options_.heartbeat_interval;
            workers_.emplace(message.routing_id, worker);
            idle_.push_back(message.routing_id);
            spdlog::info("broker: worker '{}' ready ({} connected)", peer, workers_.size());
            dispatch();
            return;
        }
        case mdp::Command::kHeartbeat:
            // MDP: a worker the broker does not know is told to reconnect (and say READY).
            if (known == workers_.end())
                send_command(message.routing_id, mdp::Command::kDisconnect);
            return;
        case mdp::Command::kReply:
            if (known == workers_.end()) {
                refuse(message, peer, "worker-reply",
                       Status::invalid_argument("a reply from a worker that is not ready"));
                send_command(message.routing_id, mdp::Command::kDisconnect);
                return;
            }
            on_reply(known->second, command);
            return;
        case mdp::Command::kDisconnect:
            if (known != workers_.end())
                worker_lost(message.routing_id, "it said DISCONNECT", false);
            return;
        case mdp::Command::kRequest:
            refuse(message, peer, "malformed",
                   Status::invalid_argument("a worker does not send REQUEST"));
            if (known != workers_.end()) {
                worker_lost(message.routing_id, "it sent REQUEST", true);
            } else {
                send_command(message.routing_id, mdp::Command::kDisconnect);
            }
            return;
    }
}

void Broker::tick() {
    const auto now = clock_.now();
    std::vector<std::pair<std::string, std::string>> lost;  // routing id, why
    for (auto& [routing_id, worker] : workers_) {
        if (now > worker.expiry) {
            lost.emplace_back(
                routing_id, "no heartbeat for " + std::to_string(options_.liveness) + " intervals");
        } else if (now >= worker.heartbeat_at) {
            send_command(routing_id, mdp::Command::kHeartbeat);
            worker.heartbeat_at = now + options_.heartbeat_interval;
        }
    }
    for (const auto& [routing_id, why] : lost) worker_lost(routing_id, why, false);
    // A revoked key loses its workers at once (the server also closes its connections).
    std::vector<std::string> revoked;
    for (const auto& [routing_id, worker] : workers_) {
        if (!hooks_.worker_allowed(worker.name)) revoked.push_back(routing_id);
    }
    for (const std::string& routing_id : revoked) {
        worker_lost(routing_id, "its key is no longer registered as a worker (revoked?)", true);
    }
    // A worker still holding a job past its deadline loses it to the coordinator's threads.
    std::vector<std::string> hung;
    if (options_.worker_grace.count() > 0) {
        for (const auto& [ticket, job] : jobs_) {
            const bool cancelled = job.transfer.cancelled && job.transfer.cancelled->load();
            if (!job.answered && !cancelled && !job.worker_routing_id.empty() &&
                now > job.transfer.deadline) {
                hung.push_back(job.worker_routing_id);
            }
        }
    }
    for (const std::string& routing_id : hung) take_back(routing_id);
    if (!hung.empty()) dispatch();
    std::vector<uint64_t> done;
    std::vector<std::string> stop;  // workers running a job whose client disconnected
    for (auto& [ticket, job] : jobs_) {
        if (job.answered) continue;
        if (job.transfer.cancelled && job.transfer.cancelled->load()) {
            fail(job, Status::cancelled("the client disconnected; transfer cancelled"), "");
            if (!job.worker_routing_id.empty()) stop.push_back(job.worker_routing_id);
        } else if (now > job.transfer.deadline) {
            fail(job,
                 Status::timeout("the transfer ran past its deadline; send a shorter motion "
                                 "or fewer steps"),
                 "");
        } else {
            continue;
        }
        if (job.worker_routing_id.empty())
            done.push_back(ticket);  // a running one waits for its reply
    }
    for (uint64_t ticket : done) forget(ticket);
    // MDP has no command that cancels a job: DISCONNECT makes the worker abandon it at its next
    // diffusion step and connect again, so the worker is free then, not when the job would end.
    // (A job past its deadline stops on the worker by itself: the worker has the deadline.)
    for (const std::string& routing_id : stop) {
        worker_lost(routing_id, "its job's client disconnected; told to stop the job", true);
    }
}

void Broker::shutdown() {
    for (auto& [ticket, job] : jobs_) {
        fail(job, Status::unavailable("the coordinator is shutting down; try again later"), "");
    }
    jobs_.clear();
    queue_.clear();
    for (const auto& [routing_id, worker] : workers_) {
        send_command(routing_id, mdp::Command::kDisconnect);
    }
    workers_.clear();
    idle_.clear();
}

}  // namespace sb::coord
