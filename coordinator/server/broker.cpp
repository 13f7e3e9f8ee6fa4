#include "coordinator/server/broker.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <vector>

#include "common/bundle/bundle_check.h"
#include "common/util/digest.h"
#include "coordinator/server/replies.h"

namespace sb::coord {

namespace mdp = net::mdp;
using Clock = util::Clock;

namespace {

std::string model_name(const RegistryEntry& entry) {
    return entry.style + "/" + std::to_string(entry.version);
}

bool same_model(const mdp::ModelRef& ref, const RegistryEntry& entry) {
    return ref.style == entry.style && ref.version == entry.version &&
           ref.manifest_sha256 == entry.manifest_sha256;
}

mdp::ModelRef model_ref(const RegistryEntry& entry) {
    return mdp::ModelRef{entry.style, entry.version, entry.manifest_sha256};
}

// `length` bytes at `offset` of the stream manifest.json || manifest.sig || weights.safetensors.
Result<std::string> read_stream(const std::filesystem::path& dir, const uint64_t sizes[3],
                                uint64_t offset, uint64_t length) {
    const char* files[3] = {bundle::kManifestFile, bundle::kSignatureFile, bundle::kWeightsFile};
    std::string out;
    out.reserve(length);
    uint64_t start = 0;
    for (int i = 0; i < 3 && out.size() < length; ++i) {
        const uint64_t end = start + sizes[i];
        if (offset + out.size() < end) {
            const uint64_t at = offset + out.size() - start;
            const uint64_t take = std::min<uint64_t>(length - out.size(), sizes[i] - at);
            std::ifstream in(dir / files[i], std::ios::binary);
            in.seekg(static_cast<std::streamoff>(at));
            std::string part(take, '\0');
            in.read(part.data(), static_cast<std::streamsize>(take));
            if (!in) return Status::internal("cannot read " + (dir / files[i]).string());
            out += part;
        }
        start = end;
    }
    return out;
}

}  // namespace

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

void Broker::on_reply(Worker& worker, const mdp::WorkerMessage& reply) {
    const std::string routing_id = worker.routing_id;
    const std::string name = worker.name;
    std::optional<uint64_t> ticket;
    if (worker.job && reply.job == std::to_string(*worker.job)) ticket = worker.job;
    const std::string payload_sha = reply.body.size() == 2 ? util::sha256_hex(reply.body[1]) : "";
    const uint64_t payload_size = reply.body.size() == 2 ? reply.body[1].size() : 0;
    if (!ticket) {
        (void)hooks_.record(name, "worker-reply", payload_size, payload_sha, "refused",
                            "a reply to a job it does not hold", {});
        return;
    }
    worker.job.reset();
    idle_.push_back(routing_id);
    Job& job = jobs_.at(*ticket);
    job.worker_routing_id.clear();
    json::Object detail = job_detail(job);
    detail["worker"] = name;
    if (job.answered) {
        (void)hooks_.record(name, "worker-reply", payload_size, payload_sha, "refused",
                            "late: the job was already answered (deadline passed or client gone)",
                            detail);
        forget(*ticket);
        dispatch();
        return;
    }
    Result<net::Reply> decoded = net::decode_reply(reply.body);
    // A result must answer this job: the request's record echoed, the job's model versions.
    const auto* answer = decoded.ok() ? std::get_if<net::TransferReply>(&decoded->body) : nullptr;
    const bool result = answer != nullptr && !decoded->payload.empty() &&
                        answer->audit_seq == job.transfer.audit_seq &&
                        answer->from_version == job.transfer.from.version &&
                        answer->to_version == job.transfer.to.version;
    const bool error = decoded.ok() && std::holds_alternative<net::ErrorReply>(decoded->body);
    if (!result && !error) {
        (void)hooks_.record(name, "worker-reply", payload_size, payload_sha, "refused",
                            decoded.ok() ? "neither this job's transfer result nor an error"
                                         : decoded.status().message(),
                            detail);
        fail(job, Status::internal("worker '" + name + "' sent a malformed reply"), name);
        forget(*ticket);
        dispatch();
        return;
    }
    if (error) {
        const net::ErrorReply& why = std::get<net::ErrorReply>(decoded->body);
        detail["error"] = why.code;
        (void)hooks_.record(name, "worker-reply", 0, "", "accepted", "transfer failed: " + why.code,
                            detail);
        job.answered = true;
        (void)hooks_.record(job.transfer.peer, "transfer-reply", 0, "", "failed",
                            "transfer failed: " + why.code, detail);
        net::Reply to_client;
        to_client.id = job.transfer.request_id;
        to_client.body = why;
        send(job.transfer.routing_id, net::encode_reply(to_client));
        hooks_.finished(job.transfer);
        forget(*ticket);
        dispatch();
        return;
    }
    std::string_view bvh = decoded->payload;
    const std::string sha = util::sha256_hex(bvh);
    const bool recheck = options_.worker_recheck_share > 0 &&
                         std::bernoulli_distribution(options_.worker_recheck_share)(recheck_rng_);
    const std::optional<bundle::Ed25519PublicKey> worker_key =
        recheck ? hooks_.site_key(name) : std::nullopt;
    if (worker_key) {
        // The coordinator's re-run answers the client; the worker's bytes are only compared.
        detail["recheck"] = true;
        (void)hooks_.record(name, "worker-reply", bvh.size(), sha, "accepted",
                            "re-run on the coordinator to check it", detail);
        TransferJob transfer = std::move(job.transfer);
        transfer.check_worker = name;
        transfer.check_worker_key = *worker_key;
        transfer.check_sha256 = sha;
        transfer.deadline += options_.worker_grace;
        forget(*ticket);
        hooks_.run_locally(std::move(transfer));
        dispatch();
        return;
    }
    Result<audit::Receipt> sent = Status::unavailable("audit log unavailable");
    if (hooks_.record(name, "worker-reply", bvh.size(), sha, "accepted", "", detail).ok()) {
        sent =
            hooks_.record(job.transfer.peer, "transfer-reply", bvh.size(), sha, "sent", "", detail);
    }
    if (!sent.ok()) {
        fail(job, Status::unavailable("audit log unavailable"), name);
        forget(*ticket);
        dispatch();
        return;
    }
    net::TransferReply result_reply{job.transfer.from.version, job.transfer.to.version,
                                    job.transfer.audit_seq, std::nullopt};
    if (job.transfer.request.want_receipt) {
        Result<net::TransferReceipt> receipt = hooks_.receipt(job.transfer, *sent, bvh, name);
        if (!receipt.ok()) {
            fail(job, receipt.status(), name);
            forget(*ticket);
            dispatch();
            return;
        }
        result_reply.receipt = std::move(*receipt);
    }
    job.answered = true;
    net::Reply to_client;
    to_client.id = job.transfer.request_id;
    to_client.body = std::move(result_reply);
    to_client.payload = bvh;
    send(job.transfer.routing_id, net::encode_reply(to_client));
    hooks_.finished(job.transfer);
    forget(*ticket);
    dispatch();
}

void Broker::serve_model(const Worker* worker, const net::InboundMessage& message,
                         const std::string& peer, const mdp::ClientMessage& request) {
    auto answer = [&](std::vector<std::string_view> body) {
        send(message.routing_id, mdp::encode(mdp::ClientMessage{request.service, std::move(body)}));
    };
    auto refuse_fetch = [&](const Status& why) {
        refuse(message, peer, "model-fetch", why);
        const std::string error = mdp::encode_model_error(why);
        answer({error});
    };
    if (request.service != mdp::kModelService) {
        refuse_fetch(Status::not_found("no service " + net::quote_untrusted(request.service)));
        return;
    }
    if (worker == nullptr) {
        refuse_fetch(
            Status::permission_denied("only a ready worker may fetch models (send READY)"));
        return;
    }
    if (request.body.size() != 1) {
        refuse_fetch(Status::invalid_argument("a model fetch is one frame"));
        return;
    }
    Result<mdp::ModelFetch> fetch = mdp::decode_model_fetch(request.body[0]);
    if (!fetch.ok()) {
        refuse_fetch(fetch.status());
        return;
    }
    // Least privilege: the models of the job the worker holds (its two styles and the bases they
    // adapt), by digest, nothing else.
    const RegistryEntry* entry = nullptr;
    if (worker->job) {
        const TransferJob& job = jobs_.at(*worker->job).transfer;
        if (same_model(fetch->model, job.from)) entry = &job.from;
        if (same_model(fetch->model, job.to)) entry = &job.to;
        for (const RegistryEntry& base : job.bases) {
            if (same_model(fetch->model, base)) entry = &base;
        }
    }
    if (entry == nullptr) {
        refuse_fetch(
            Status::permission_denied("a worker may fetch only the models of the job it "
                                      "holds, by their digest"));
        return;
    }
    std::optional<bundle::Ed25519PublicKey> site_key = hooks_.site_key(entry->site);
    if (!site_key) {
        refuse_fetch(Status::not_found("the site of " + model_name(*entry) + " is not registered"));
        return;
    }
    const std::filesystem::path dir = registry_.version_dir(entry->style, entry->version);
    uint64_t sizes[3] = {0, 0, 0};
    const char* files[3] = {bundle::kManifestFile, bundle::kSignatureFile, bundle::kWeightsFile};
    for (int i = 0; i < 3; ++i) {
        std::error_code ec;
        sizes[i] = std::filesystem::file_size(dir / files[i], ec);
        if (ec) {
            refuse_fetch(Status::internal("model " + model_name(*entry) + " is unreadable"));
            return;
        }
    }
    mdp::ModelChunk chunk;
    chunk.model = fetch->model;
    chunk.site = entry->site;
    chunk.site_key = util::to_hex(*site_key);
    chunk.manifest_bytes = sizes[0];
    chunk.signature_bytes = sizes[1];
    chunk.weights_bytes = sizes[2];
    chunk.offset = fetch->offset;
    if (fetch->offset >= chunk.total()) {
        refuse_fetch(Status::invalid_argument("offset past the end of the model"));
        return;
    }
    const uint64_t length = std::min<uint64_t>(net::kChunkBytes, chunk.total() - fetch->offset);
    Result<std::string> bytes = read_stream(dir, sizes, fetch->offset, length);
    if (!bytes.ok()) {
        refuse_fetch(bytes.status());
        return;
    }
    json::Object detail;
    detail["model"] = model_name(*entry);
    detail["manifest_sha256"] = entry->manifest_sha256;
    detail["offset"] = static_cast<int64_t>(fetch->offset);
    if (!hooks_
             .record(peer, "model-fetch", bytes->size(), util::sha256_hex(*bytes), "sent", "",
                     detail)
             .ok()) {
        const std::string error =
            mdp::encode_model_error(Status::unavailable("audit log unavailable"));
        answer({error});
        return;
    }
    const std::string header = mdp::encode_model_chunk(chunk);
    answer({header, *bytes});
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
