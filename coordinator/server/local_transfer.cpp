#include "coordinator/server/local_transfer.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <exception>

#include "common/util/digest.h"
#include "coordinator/server/receipts.h"

namespace sb::coord {

LocalTransferRunner::LocalTransferRunner(const ServerLimits& limits, TransferHandler run_transfer,
                                         AuditRecorder& audit, const net::SecretIdentity& identity,
                                         const util::Clock& clock, RevokeWorker revoke_worker)
    : limits_(limits),
      run_transfer_(std::move(run_transfer)),
      audit_(audit),
      identity_(identity),
      clock_(clock),
      revoke_worker_(std::move(revoke_worker)) {}

bool LocalTransferRunner::check_worker_result(const TransferJob& job,
                                              std::string_view output) const {
    const std::string sha = util::sha256_hex(output);
    json::Object detail;
    detail["request_seq"] = job.audit_seq;
    detail["client"] = job.peer;
    detail["worker_sha256"] = job.check_sha256;
    if (sha == job.check_sha256) {
        (void)audit_.record(job.check_worker, "worker-check", output.size(), sha, "accepted",
                            "the coordinator's re-run gave the worker's bytes", detail);
        return true;
    }
    (void)audit_.record(job.check_worker, "worker-check", output.size(), sha, "failed",
                        "the worker's bytes differ from the coordinator's re-run; its key is "
                        "revoked",
                        detail);
    spdlog::error(
        "worker '{}' returned other bytes than the coordinator's re-run of request {}; "
        "revoking its key",
        job.check_worker, job.audit_seq);
    Status revoked = revoke_worker_ ? revoke_worker_(job.check_worker)
                                    : Status::internal("no way to revoke a worker");
    if (!revoked.ok()) {
        spdlog::error("cannot revoke worker '{}': {} (revoke it with `coordinator sites revoke`)",
                      job.check_worker, revoked.message());
    }
    return false;
}

Outgoing LocalTransferRunner::run(const TransferJob& job) const {
    json::Object detail;
    detail["from"] = job.from.style + "/" + std::to_string(job.from.version);
    detail["to"] = job.to.style + "/" + std::to_string(job.to.version);
    detail["request_seq"] = job.audit_seq;
    Result<std::string> out = Status::internal("transfer did not run");
    auto deadline = job.deadline != util::Clock::time_point{}
                        ? job.deadline
                        : clock_.now() + limits_.transfer_deadline;
    TransferControl control;
    control.max_motion_seconds = limits_.max_motion_seconds;
    control.max_transfer_frames = limits_.max_transfer_frames;
    control.interrupted = [&]() -> Status {
        if (job.cancelled && job.cancelled->load()) {
            return Status::cancelled("the client disconnected; transfer cancelled");
        }
        if (clock_.now() > deadline) {
            char limit[32];
            std::snprintf(limit, sizeof(limit), "%.1f",
                          static_cast<double>(limits_.transfer_deadline.count()) / 1000.0);
            return Status::timeout(
                "the transfer ran past its deadline (transfer_deadline = " + std::string(limit) +
                " s); send a shorter motion or fewer steps");
        }
        return {};
    };
    try {
        if (Status stop = control.interrupted(); !stop.ok()) {
            out = stop;  // cancelled while it waited
        } else {
            out = run_transfer_(job.request, job.bvh, job.from, job.to, control);
        }
    } catch (const std::exception& e) {
        out = Status::internal(std::string("transfer failed: ") + e.what());
    }
    if (out.ok() && out->size() > net::kMaxPayloadBytes) {
        out = Status::invalid_argument("the transferred motion is " + std::to_string(out->size()) +
                                       " bytes, over the reply limit; send a shorter motion");
    }
    // A checked worker result that matched is the worker's: its reply and receipt name it.
    TransferRunner runner;
    if (out.ok() && !job.check_worker.empty() && check_worker_result(job, *out)) {
        runner = TransferRunner{job.check_worker, job.check_worker_key, job.check_worker_signature};
        detail["worker"] = job.check_worker;
        detail["worker_signature"] = job.check_worker_signature;
        detail["checked"] = true;
    }
    if (!out.ok()) {
        // The log gets a fixed code, never the message: a parser's message quotes the client's
        // motion (joint names, values), which must not become permanent.
        detail["error"] = std::string(status_code_name(out.status().code()));
        (void)audit_.record(
            job.peer, "transfer-reply", 0, "", "failed",
            "transfer failed: " + std::string(status_code_name(out.status().code())), detail);
        return Outgoing{job.routing_id, error_frames(job.request_id, out.status())};
    }
    Result<audit::Receipt> sent = audit_.record(job.peer, "transfer-reply", out->size(),
                                                util::sha256_hex(*out), "sent", "", detail);
    if (!sent.ok()) {
        return Outgoing{job.routing_id, error_frames(job.request_id, AuditRecorder::unavailable())};
    }
    net::TransferReply reply{job.from.version, job.to.version, job.audit_seq, std::nullopt};
    if (job.request.want_receipt) {
        Result<net::TransferReceipt> receipt = make_transfer_receipt(
            identity_, job.peer, job.from, job.to, job.audit_seq, job.bvh, *sent, *out, runner);
        if (!receipt.ok()) {
            return Outgoing{job.routing_id, error_frames(job.request_id, receipt.status())};
        }
        reply.receipt = std::move(*receipt);
    }
    return Outgoing{job.routing_id, reply_frames(job.request_id, std::move(reply), *out)};
}

}  // namespace sb::coord
