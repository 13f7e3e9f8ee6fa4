#include "coordinator/server/request_handlers.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <optional>
#include <tuple>
#include <variant>
#include <vector>

#include "common/motion/motion_size.h"
#include "coordinator/server/receipts.h"
#include "coordinator/server/replies.h"
#include "coordinator/server/transfer_cost.h"

namespace sb::coord {

namespace {

constexpr const char* kServerName = "stylebridge-coordinator 0.1.0";

// The role a request kind needs ("" when every role may send it).
std::string role_required(const net::RequestBody& body) {
    if (std::holds_alternative<net::PublishBeginRequest>(body) ||
        std::holds_alternative<net::PublishChunkRequest>(body) ||
        std::holds_alternative<net::PublishCommitRequest>(body)) {
        return "site";
    }
    if (std::holds_alternative<net::TransferRequest>(body)) return "client";
    return "";
}

}  // namespace

void RequestHandlers::send(const Call& call, const std::vector<std::string>& frames) {
    net::send_to(call.router, call.message.routing_id, frames);
}

void RequestHandlers::refuse(const Call& call, const Status& why, json::Object detail) {
    std::string decision_reason = why.message();
    (void)p_.audit.record(call.peer, call.kind, call.message.total_bytes, call.message.sha256,
                          "refused", decision_reason, std::move(detail));
    send(call, error_frames(call.id, why));
}

bool RequestHandlers::accept(const Call& call, const std::string& reason, json::Object detail) {
    if (p_.audit
            .record(call.peer, call.kind, call.message.total_bytes, call.message.sha256, "accepted",
                    reason, std::move(detail))
            .ok()) {
        return true;
    }
    refuse(call, AuditRecorder::unavailable());
    return false;
}

void RequestHandlers::handle(zmq::socket_t& router, const net::InboundMessage& message) {
    std::vector<std::string_view> views = message.views();
    Call call{router, message, views.empty() ? 0 : net::peek_request_id(views[0]),
              message.user_id.value_or(""), ""};
    const ServerLimits& limits = p_.options.limits;
    // Decode first (bounded), so the record names what was asked for.
    Result<net::Request> request = Status::invalid_argument("");
    if (message.frame_count > net::kMaxFrames || message.total_bytes > limits.max_message_bytes) {
        // Over the byte cap its connection goes too: libzmq had to buffer all of it.
        bool too_big = message.total_bytes > limits.max_message_bytes;
        if (too_big) p_.connections.schedule_drop(message.source_fd);
        request = Status::invalid_argument(
            "message of " + std::to_string(message.frame_count) + " frames and " +
            std::to_string(message.total_bytes) + " bytes is over the limits (" +
            std::to_string(net::kMaxFrames) +
            " frames, max_message_bytes = " + std::to_string(limits.max_message_bytes) + " bytes)" +
            (too_big ? "; the connection is closed" : ""));
    } else {
        request = net::decode_request(views);
    }
    call.kind = request.ok() ? std::string(net::request_kind(request->body)) : "malformed";
    if (call.peer.empty()) {
        // Cannot happen with the ZAP handler in place; fail closed if it ever does.
        refuse(call, Status::permission_denied("connection has no authenticated identity"));
        return;
    }
    Result<SiteList> list = p_.sites.get();
    if (!list.ok()) {
        refuse(call, Status::internal("the coordinator's allowlist is unreadable"));
        return;
    }
    const SiteEntry* me = list->find_name(call.peer);
    if (me == nullptr || me->revoked) {
        p_.connections.schedule_drop(message.source_fd);
        refuse(call, Status::permission_denied("'" + call.peer + "' is " +
                                               (me == nullptr
                                                    ? std::string("no longer registered")
                                                    : "revoked (since " + me->revoked_at + ")")));
        return;
    }
    if (Status admitted = p_.connections.admit_connection(call.peer, message.source_fd);
        !admitted.ok()) {
        refuse(call, admitted);
        return;
    }
    if (me->role == Role::kWorker) {
        p_.broker.on_message(message, call.peer);  // MDP (common/net/mdp.h), audited there
        return;
    }
    if (Status within = p_.connections.admit_message(call.peer); !within.ok()) {
        tally_.add(call.peer, call.kind, RequestTally::Outcome::kRateLimited);
        send(call, error_frames(call.id, within));
        return;
    }
    if (!request.ok()) {
        // A message over the size limits keeps its own record (its size is the evidence); one
        // that does not decode is counted.
        if (message.frame_count > net::kMaxFrames ||
            message.total_bytes > limits.max_message_bytes) {
            refuse(call, request.status());
        } else {
            tally_.add(call.peer, call.kind, RequestTally::Outcome::kRefused);
            send(call, error_frames(call.id, request.status()));
        }
        return;
    }
    std::string role = role_required(request->body);
    if (!role.empty() && role != role_name(me->role)) {
        refuse(call, Status::permission_denied("'" + call.peer + "' is registered as a " +
                                               std::string(role_name(me->role)) + "; " + call.kind +
                                               " needs the role " + role));
        return;
    }
    std::visit([&](const auto& body) { on(call, *request, body); }, request->body);
}

void RequestHandlers::summarize(bool final_summary) {
    const auto now = p_.options.clock->now();
    if (!final_summary && now - last_summary_ < p_.options.limits.request_summary_interval) return;
    const double seconds = std::chrono::duration<double>(now - last_summary_).count();
    last_summary_ = now;
    std::vector<std::string> written;
    for (const auto& [peer, counts] : tally_.counts()) {
        json::Object detail = counts.to_detail();
        detail["interval_s"] = std::round(seconds * 10.0) / 10.0;
        if (!p_.audit.record(peer, "requests", 0, "", "recorded", counts.to_reason(), detail)
                 .ok()) {
            break;  // the log is unavailable: every count waits for the next summary
        }
        written.push_back(peer);
    }
    for (const std::string& peer : written) tally_.forget(peer);
}

void RequestHandlers::on(const Call& call, const net::Request& request, const net::PingRequest&) {
    const SiteEntry* me = nullptr;
    Result<SiteList> list = p_.sites.get();
    if (list.ok()) me = list->find_name(call.peer);
    std::string role = me ? std::string(role_name(me->role)) : "";
    tally_.add(call.peer, call.kind, RequestTally::Outcome::kAccepted);
    send(call, reply_frames(request.id, net::PongReply{call.peer, role, kServerName}));
}

// The head is the record of this request itself, so it covers everything answered before.
void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::AuditHeadRequest&) {
    Result<audit::Receipt> recorded = p_.audit.record(
        call.peer, call.kind, call.message.total_bytes, call.message.sha256, "accepted", "");
    if (!recorded.ok()) {
        refuse(call, AuditRecorder::unavailable());
        return;
    }
    Result<net::AuditHead> head = make_audit_head(p_.identity, *recorded);
    if (!head.ok()) {
        send(call, error_frames(request.id, head.status()));
        return;
    }
    send(call, reply_frames(request.id, net::AuditHeadReply{std::move(*head)}));
}

void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::ListModelsRequest&) {
    net::ModelsReply models;
    for (const RegistryEntry& e : p_.index.available()) models.models.push_back(e.info());
    tally_.add(call.peer, call.kind, RequestTally::Outcome::kAccepted);
    send(call, reply_frames(request.id, std::move(models)));
}

void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::PublishBeginRequest& begin) {
    json::Object detail;
    detail["style"] = begin.style;
    detail["total_bytes"] = static_cast<int64_t>(begin.total_bytes());
    detail["sha256"] = begin.sha256;
    if (Status owned = p_.index.check_owner(begin.style, call.peer); !owned.ok()) {
        refuse(call, owned, detail);
        return;
    }
    if (Status quota = check_site_quota(call.peer, p_.index.site_usage(call.peer),
                                        begin.weights_bytes, p_.options.limits);
        !quota.ok()) {
        refuse(call, quota, detail);
        return;
    }
    Result<net::UploadReply> reply = p_.uploads.begin(call.peer, begin);
    if (!reply.ok()) {
        refuse(call, reply.status(), detail);
        return;
    }
    detail["upload"] = reply->upload;
    detail["received"] = static_cast<int64_t>(reply->received);
    if (!p_.audit
             .record(call.peer, call.kind, call.message.total_bytes, call.message.sha256,
                     "accepted", reply->received > 0 ? "resuming a staged upload" : "", detail)
             .ok()) {
        // A new staging area the log does not show is removed; a resumed one stays staged.
        if (reply->received == 0) p_.uploads.discard(reply->upload);
        refuse(call, AuditRecorder::unavailable());
        return;
    }
    send(call, reply_frames(request.id, *reply));
}

void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::PublishChunkRequest& chunk) {
    json::Object detail;
    detail["upload"] = chunk.upload;
    detail["offset"] = static_cast<int64_t>(chunk.offset);
    detail["bytes"] = static_cast<int64_t>(request.payload.size());
    if (p_.jobs.committing(chunk.upload)) {
        refuse(call,
               Status::invalid_argument("upload " + chunk.upload +
                                        " is being committed; no more chunks"),
               detail);
        return;
    }
    Result<net::UploadReply> reply = p_.uploads.write_chunk(call.peer, chunk, request.payload);
    if (!reply.ok()) {
        refuse(call, reply.status(), detail);
        return;
    }
    // On a failed record the staged bytes are not visible anywhere; the peer resends after the
    // refusal and publish-begin tells it where the staged bytes end.
    if (!accept(call, "", detail)) return;
    send(call, reply_frames(request.id, *reply));
}

void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::PublishCommitRequest& commit) {
    json::Object detail;
    detail["upload"] = commit.upload;
    // Only an upload staged complete is queued, so what waits is bounded by the sites with one
    // (one upload per site) and by max_queued_commits; the registry thread checks it again.
    if (Status complete = p_.uploads.check_complete(call.peer, commit.upload); !complete.ok()) {
        refuse(call, complete, detail);
        return;
    }
    Status queued = p_.jobs.queue_commit(CommitJob{call.message.routing_id, request.id, call.peer,
                                                   commit.upload, call.message.total_bytes,
                                                   call.message.sha256});
    if (!queued.ok()) refuse(call, queued, detail);
}

std::string RequestHandlers::workers_forbidden(const std::string& client, const RegistryEntry& from,
                                               const RegistryEntry& to,
                                               const std::vector<RegistryEntry>& bases) const {
    const auto& clients = p_.options.no_workers_for_clients;
    if (std::find(clients.begin(), clients.end(), client) != clients.end()) {
        return "client '" + client + "' (--no-workers-for-client)";
    }
    const auto& styles = p_.options.no_workers_for_styles;
    std::vector<const RegistryEntry*> models{&from, &to};
    for (const RegistryEntry& base : bases) models.push_back(&base);
    for (const RegistryEntry* model : models) {
        if (std::find(styles.begin(), styles.end(), model->style) != styles.end()) {
            return "style '" + model->style + "' (--no-workers-for-style)";
        }
    }
    return "";
}

void RequestHandlers::on(const Call& call, const net::Request& request,
                         const net::TransferRequest& transfer) {
    const ServerLimits& limits = p_.options.limits;
    json::Object detail;
    detail["from"] = transfer.from_style;
    detail["to"] = transfer.to_style;
    detail["method"] = transfer.method;
    detail["steps"] = transfer.steps;
    detail["motion_bytes"] = static_cast<int64_t>(request.payload.size());
    if (transfer.coordinator_only) detail["coordinator_only"] = true;
    std::optional<RegistryEntry> from = p_.index.find(transfer.from_style, transfer.from_version);
    std::optional<RegistryEntry> to = p_.index.find(transfer.to_style, transfer.to_version);
    for (const auto& [style, version, entry] :
         {std::make_tuple(transfer.from_style, transfer.from_version, from),
          std::make_tuple(transfer.to_style, transfer.to_version, to)}) {
        if (entry) continue;
        if (version == 0) {
            refuse(call,
                   Status::not_found("no model of style '" + style +
                                     "' in the registry, or all its versions are "
                                     "withdrawn (see list-models)"),
                   detail);
        } else {
            refuse(call,
                   Status::not_found("no version " + std::to_string(version) + " of style '" +
                                     style + "' in the registry (see list-models)"),
                   detail);
        }
        return;
    }
    detail["from_version"] = from->version;
    detail["to_version"] = to->version;
    for (const RegistryEntry* entry : {&*from, &*to}) {
        std::string withdrawn = p_.index.withdrawn_reason(*entry);
        if (withdrawn.empty()) continue;
        refuse(call,
               Status::not_found(
                   "model " + entry->style + "/" + std::to_string(entry->version) + " is " +
                   (withdrawn.rfind("withdrawn", 0) == 0 ? "" : "unavailable: ") + withdrawn),
               detail);
        return;
    }
    Result<std::vector<RegistryEntry>> bases = p_.index.transfer_bases(*from, *to);
    if (!bases.ok()) {
        refuse(call, bases.status(), detail);
        return;
    }
    // The motion's size before anything is queued, from its BVH header and a count of its
    // frame lines: nothing of it parsed, no model loaded, no worker waited for.
    Result<motion::BvhHeader> header = motion::read_bvh_header(request.payload, "the motion sent");
    if (!header.ok()) {
        // The parser's message quotes the motion (joint names): the client hears it, the log
        // keeps a fixed code.
        detail["error"] = std::string(status_code_name(header.status().code()));
        (void)p_.audit.record(call.peer, call.kind, call.message.total_bytes, call.message.sha256,
                              "refused", "the motion sent is not a valid BVH file", detail);
        send(call, error_frames(request.id, header.status()));
        return;
    }
    detail["motion_frames"] = header->frame_lines;
    const double model_fps = p_.index.model_fps(*from);
    if (Status fits = check_motion_limits(*header, model_fps, limits.max_motion_seconds,
                                          limits.max_transfer_frames);
        !fits.ok()) {
        refuse(call, fits, detail);
        return;
    }
    // Only this thread queues work, so what load() reads holds until the job is queued below.
    const JobQueues::TransferLoad load = p_.jobs.load(call.peer);
    if (load.stopping) {
        refuse(call, Status::unavailable("the coordinator is shutting down; try again later"),
               detail);
        return;
    }
    if (load.client_share >= limits.max_transfers_per_client) {
        refuse(call,
               Status::unavailable(
                   "'" + call.peer + "' already has " + std::to_string(load.client_share) +
                   " transfers running or waiting (max_transfers_per_client = " +
                   std::to_string(limits.max_transfers_per_client) + "); wait for one to finish"),
               detail);
        return;
    }
    // Admission by cost: the client's transfers running or waiting, this one's estimate added,
    // within max_cost_per_client (transfer_cost.h).
    const TransferCost cost =
        estimate_transfer_cost(transfer, *header, model_fps, p_.index.model_clip_frames(*from),
                               transfer_parameters(*from, *to, *bases));
    detail["cost"] = static_cast<int64_t>(std::llround(cost.units));
    if (Status fits = check_client_cost(call.peer, load.client_cost, cost,
                                        static_cast<double>(limits.max_cost_per_client));
        !fits.ok()) {
        refuse(call, fits, detail);
        return;
    }
    // With workers connected the broker's queue is the one that counts, unless the client asked
    // that no worker see its motion, or the operator forbade workers for its styles or for it:
    // then the coordinator's own threads run it.
    const int workers = p_.options.config.workers;
    const std::string forbidden = workers_forbidden(call.peer, *from, *to, *bases);
    const bool remote = p_.broker.has_workers() && !transfer.coordinator_only && forbidden.empty();
    const int waiting = remote ? p_.broker.waiting() : load.waiting;
    const int free_workers = remote ? p_.broker.idle_workers() : workers - load.running;
    if (waiting - free_workers >= p_.options.config.transfer_queue) {
        refuse(call,
               Status::unavailable("all " + std::to_string(workers) +
                                   " transfer workers are busy and " + std::to_string(waiting) +
                                   " transfers wait; try again later"),
               detail);
        return;
    }
    if (!forbidden.empty()) detail["no_workers"] = forbidden;
    Result<audit::Receipt> receipt = p_.audit.record(call.peer, call.kind, call.message.total_bytes,
                                                     call.message.sha256, "accepted", "", detail);
    if (!receipt.ok()) {
        send(call, error_frames(request.id, AuditRecorder::unavailable()));
        return;
    }
    TransferJob job{call.message.routing_id,
                    request.id,
                    call.peer,
                    transfer,
                    std::string(request.payload),
                    *from,
                    *to,
                    receipt->seq,
                    call.message.source_fd,
                    std::make_shared<std::atomic<bool>>(false),
                    {},
                    std::move(*bases)};
    job.motion_header = std::move(*header);
    job.model_fps = model_fps;
    job.cost = cost.units;
    p_.jobs.accept_transfer(job);
    if (remote) {
        p_.broker.submit(std::move(job));
    } else {
        p_.jobs.queue_transfer(std::move(job));
    }
}

}  // namespace sb::coord
