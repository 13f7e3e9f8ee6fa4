#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <span>

#include "common/motion/bvh.h"
#include "common/net/statements.h"
#include "common/util/digest.h"
#include "coordinator/server/broker.h"

// What the broker does with a worker's answer to its job: an error passed on, a result checked
// against the job, sent on with its receipt, or re-run on the coordinator to check it.
namespace sb::coord {

namespace mdp = net::mdp;

void Broker::on_reply(Worker& worker, const mdp::WorkerMessage& reply) {
    const std::string routing_id = worker.routing_id;
    const std::string name = worker.name;
    std::optional<uint64_t> ticket;
    if (worker.job && reply.job == std::to_string(*worker.job)) ticket = worker.job;
    // A result is [reply header] [BVH] [the worker's signature of the result]; an error is
    // [reply header] alone.
    const bool has_payload = reply.body.size() >= 2;
    const std::string payload_sha = has_payload ? util::sha256_hex(reply.body[1]) : "";
    const uint64_t payload_size = has_payload ? reply.body[1].size() : 0;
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
    const std::span<const std::string_view> reply_frames(reply.body.data(),
                                                         std::min<size_t>(reply.body.size(), 2));
    Result<net::Reply> decoded = net::decode_reply(reply_frames);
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
    // The worker's Ed25519 signature over exactly this job's result, by its registered key.
    const std::string signature = reply.body.size() == 3 && reply.body[2].size() == 128
                                      ? std::string(reply.body[2])
                                      : std::string();
    {
        const net::WorkerResult signed_result{job.transfer.audit_seq,
                                              util::sha256_hex(job.transfer.bvh),
                                              job.transfer.from.style,
                                              job.transfer.from.version,
                                              job.transfer.to.style,
                                              job.transfer.to.version,
                                              sha,
                                              static_cast<int64_t>(bvh.size())};
        const std::optional<bundle::Ed25519PublicKey> key = hooks_.site_key(name);
        if (signature.empty() || !key ||
            !net::worker_result_signature_valid(signed_result, signature, *key)) {
            reject_result(routing_id, *ticket, bvh.size(), sha,
                          signature.empty()
                              ? "its result carries no signature"
                              : "its result's signature does not verify with its registered key");
            return;
        }
    }
    if (Status shape = check_returned_motion(job.transfer, bvh); !shape.ok()) {
        reject_result(routing_id, *ticket, bvh.size(), sha, shape.message());
        return;
    }
    detail["worker_signature"] = signature;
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
        transfer.check_worker_signature = signature;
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
        Result<net::TransferReceipt> receipt =
            hooks_.receipt(job.transfer, *sent, bvh, name, signature);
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

namespace {

std::string shortest(double value) {
    char text[32];
    std::snprintf(text, sizeof(text), "%g", value);
    return text;
}

}  // namespace

Status check_returned_motion(const TransferJob& job, std::string_view bvh) {
    const motion::BvhHeader& sent = job.motion_header;
    const int64_t frames =
        job.model_fps > 0 ? motion::resampled_frame_count(sent.frame_lines, sent.fps, job.model_fps)
                          : 0;
    // What format_bvh writes for that motion: the hierarchy, then a line per frame of at most six
    // channels per joint of at most kMaxValueBytes each.
    constexpr uint64_t kMaxHierarchyBytes = 64u << 10;
    constexpr uint64_t kMaxValueBytes = 16;
    const uint64_t bound =
        kMaxHierarchyBytes + static_cast<uint64_t>(std::max<int64_t>(frames, 1)) *
                                 (static_cast<uint64_t>(sent.joints) * 6 * kMaxValueBytes + 2);
    if (bvh.size() > bound) {
        return Status::invalid_argument("its result is " + std::to_string(bvh.size()) +
                                        " bytes, more than the " + std::to_string(bound) +
                                        " a motion of that size can take");
    }
    motion::BvhReadOptions bounds;
    bounds.max_bytes = bound;
    Result<motion::BvhHeader> got = motion::read_bvh_header(bvh, "the worker's result", bounds);
    // A fixed reason: the parser's message would quote the motion's joint names into the log.
    if (!got.ok()) return Status::invalid_argument("its result is not a valid BVH file");
    if (got->joint_names != sent.joint_names || got->joint_parents != sent.joint_parents) {
        return Status::invalid_argument("its result is not on the skeleton of the motion sent (" +
                                        std::to_string(got->joints) + " joints, sent " +
                                        std::to_string(sent.joints) + "; or other names)");
    }
    if (job.model_fps > 0 &&
        (got->frame_lines != frames || std::abs(got->fps - job.model_fps) > 1e-3 * job.model_fps)) {
        return Status::invalid_argument("its result has " + std::to_string(got->frame_lines) +
                                        " frames at " + shortest(got->fps) +
                                        " fps; the motion sent makes " + std::to_string(frames) +
                                        " at " + shortest(job.model_fps));
    }
    return {};
}

void Broker::reject_result(const std::string& routing_id, uint64_t ticket, uint64_t size,
                           const std::string& sha256, const std::string& why) {
    auto found = workers_.find(routing_id);
    if (found == workers_.end()) return;
    const std::string name = found->second.name;
    workers_.erase(found);
    idle_.erase(std::remove(idle_.begin(), idle_.end(), routing_id), idle_.end());
    send_command(routing_id, mdp::Command::kDisconnect);
    Job& job = jobs_.at(ticket);
    const int64_t strikes = ++strikes_[name];
    json::Object detail = job_detail(job);
    detail["worker"] = name;
    detail["strikes"] = strikes;
    const std::string grace = std::to_string(options_.worker_grace.count());
    (void)hooks_.record(name, "worker-reply", size, sha256, "refused",
                        why + " (strike " + std::to_string(strikes) +
                            "); the worker is dropped and the job runs on the coordinator with "
                            "worker_grace = " +
                            grace + " ms more",
                        detail);
    spdlog::warn("broker: worker '{}' refused for request {}: {} (strike {}); running it here",
                 name, job.transfer.audit_seq, why, strikes);
    TransferJob transfer = std::move(job.transfer);
    transfer.deadline += options_.worker_grace;
    jobs_.erase(ticket);
    hooks_.run_locally(std::move(transfer));
    dispatch();
}

}  // namespace sb::coord
