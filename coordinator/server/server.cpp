#include "coordinator/server/server.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>
#include <zmq.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <deque>
#include <iterator>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/motion/motion_size.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/server/broker.h"
#include "coordinator/server/connection_ledger.h"
#include "coordinator/server/receipts.h"
#include "coordinator/server/refusal_tally.h"
#include "coordinator/store/model_store.h"
#include "coordinator/store/publication.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/uploads.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {

namespace {

constexpr const char* kServerName = "stylebridge-coordinator 0.1.0";

// A connection with more than this received and not handed over has a message arriving: the
// loop then looks every kArrivingPoll instead of every poll_interval (max_unread_bytes).
constexpr uint64_t kArrivingBytes = 1u << 20;
constexpr std::chrono::milliseconds kArrivingPoll{10};

// What a request gets when its record cannot be written: nothing is done that the log does not
// show (the audit log fails closed).
Status audit_unavailable() { return Status::unavailable("audit log unavailable"); }

int64_t now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

// A message to send to one peer, built off the loop thread.
struct Outgoing {
    std::string routing_id;
    std::vector<std::string> frames;
};

struct CommitJob {
    std::string routing_id;
    uint64_t request_id = 0;
    std::string peer;
    std::string upload;
    uint64_t message_bytes = 0;
    std::string message_sha256;
};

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

Status ServerOptions::validate() const {
    if (bind.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--bind must be tcp://HOST:PORT, got '" + bind + "'");
    }
    SB_RETURN_IF_ERROR(limits.validate());
    return config.validate();
}

struct Server::Impl {
    ServerOptions options;
    StorePaths store;
    BundleValidator validate_bundle;
    TransferHandler run_transfer;
    net::SecretIdentity identity;
    int lock_fd = -1;
    std::unique_ptr<audit::AuditLog> audit;
    ReloadingFile<SiteList> sites;
    ReloadingFile<StyleAssignments> styles;
    ReloadingFile<Withdrawals> withdrawals;
    Registry registry;
    UploadArea uploads;
    std::string replies_endpoint;

    std::mutex index_mutex;
    std::vector<RegistryEntry> index;  // guarded by index_mutex
    // Highest version of each style ever recorded (registry or audit log), so a number is never
    // given twice, even when a recorded commit never became visible. Guarded by index_mutex.
    std::map<std::string, int64_t> last_version;

    // The frame rate of each model version's motions (model_fps; the loop thread's own).
    std::map<std::pair<std::string, int64_t>, double> model_fps_by_version;

    // Every registered key's connections, from its handshake on (max_connections_per_key;
    // shared by the ZAP thread and the loop thread, connection_ledger.h).
    ConnectionLedger ledger;
    // Accepted connections that have delivered no message yet, by descriptor: no earlier than
    // when they were accepted (and so than their ZAP admission; see read_monitor). Closed
    // first_message_timeout after it (the loop thread's own).
    std::map<int, std::chrono::steady_clock::time_point> silent_since;
    // When the router's monitor was last found empty: every event read later was sent after it.
    std::chrono::steady_clock::time_point monitor_drained_at = std::chrono::steady_clock::now();
    // Bytes every accepted connection has had handed over as whole messages (frames and their
    // CURVE framing), by descriptor, to tell how much of a message still arriving libzmq holds
    // (ServerLimits::max_unread_bytes). From the ACCEPTED event to the DISCONNECTED one.
    std::map<int, uint64_t> delivered_bytes;
    bool message_arriving = false;     // a connection had part of a message buffered at last look
    bool unread_unmeasurable = false;  // a message without its descriptor: the bound is off
    // Connections to shut down once their refusal had time to go out: fd -> when.
    std::map<int, std::chrono::steady_clock::time_point> pending_drops;
    std::chrono::steady_clock::time_point last_revocation_sweep;
    std::chrono::steady_clock::time_point last_upload_sweep = std::chrono::steady_clock::now();

    RefusalTally refusals;  // refused handshakes since the last summary record
    std::chrono::steady_clock::time_point last_refusal_summary = std::chrono::steady_clock::now();

    std::mutex jobs_mutex;
    std::condition_variable jobs_cv;
    std::deque<CommitJob> commit_jobs;
    std::deque<TransferJob> transfer_jobs;
    std::set<std::string> committing;  // uploads queued or being committed
    int transfers_running = 0;
    std::map<std::string, int> client_transfers;  // running or queued, per client
    // The cancellation flag of every queued or running transfer, by its client's connection.
    std::multimap<int, std::shared_ptr<std::atomic<bool>>> connection_jobs;
    bool stopping = false;
    std::atomic<int> threads_alive{0};

    std::unique_ptr<Broker> broker;  // transfer workers (broker.h); the loop thread's own

    Impl(const ServerOptions& opts, StorePaths paths)
        : options(opts),
          store(std::move(paths)),
          sites(store.sites(), &read_site_list),
          styles(store.styles(), &read_style_assignments),
          withdrawals(withdrawals_path(store), &read_withdrawals),
          registry(store.models()),
          uploads(store.uploads()),
          ledger(opts.limits.max_connections_per_key) {}

    ~Impl() {
        if (lock_fd >= 0) ::close(lock_fd);
    }

    // ---- audit -------------------------------------------------------------------------------
    Result<audit::Receipt> record(const std::string& peer, std::string kind, uint64_t size,
                                  std::string sha256, std::string decision, std::string reason,
                                  json::Object detail = {}) {
        audit::Entry entry;
        entry.peer = peer.empty() ? "unauthenticated" : peer;
        entry.kind = std::move(kind);
        entry.size = size;
        entry.sha256 = std::move(sha256);
        entry.decision = std::move(decision);
        entry.reason = net::safe_message(reason, audit::kMaxReasonLength);
        entry.detail = std::move(detail);
        Result<audit::Receipt> receipt = audit->append(entry);
        if (!receipt.ok()) spdlog::error("audit: {}", receipt.status().message());
        return receipt;
    }

    // ---- registry index ----------------------------------------------------------------------
    // Why `entry` may not be listed or transferred ("" when it may): the operator withdrew it, or
    // its site was revoked. Fails closed: an unreadable allowlist or withdrawal list withdraws all.
    std::string withdrawn_reason(const RegistryEntry& entry) {
        Result<Withdrawals> withdrawn = withdrawals.get();
        if (!withdrawn.ok() && withdrawn.status().code() != StatusCode::kNotFound) {
            return "the coordinator's withdrawal list is unreadable";
        }
        const Withdrawal* w =
            withdrawn.ok() ? withdrawn->find(entry.style, entry.version) : nullptr;
        if (w != nullptr) return "withdrawn by the operator at " + w->time + ": " + w->reason;
        Result<SiteList> list = sites.get();
        if (!list.ok()) return "the coordinator's allowlist is unreadable";
        const SiteEntry* site = list->find_name(entry.site);
        if (site == nullptr || site->revoked) {
            return "withdrawn: its site '" + entry.site + "' was revoked" +
                   (site != nullptr ? " at " + site->revoked_at : std::string());
        }
        return "";
    }

    // The versions that may be listed and transferred.
    std::vector<RegistryEntry> available_entries() {
        std::vector<RegistryEntry> all;
        {
            std::lock_guard guard(index_mutex);
            all = index;
        }
        std::vector<RegistryEntry> out;
        for (RegistryEntry& e : all) {
            if (withdrawn_reason(e).empty()) out.push_back(std::move(e));
        }
        return out;
    }

    // `version` of `style` (whether withdrawn or not: the caller says why it is refused), or its
    // latest version that is not withdrawn when `version` is 0.
    std::optional<RegistryEntry> find_entry(const std::string& style, int64_t version = 0) {
        if (version != 0) {
            std::lock_guard guard(index_mutex);
            for (const RegistryEntry& e : index) {
                if (e.style == style && e.version == version) return e;
            }
            return std::nullopt;
        }
        std::optional<RegistryEntry> best;
        for (const RegistryEntry& e : available_entries()) {
            if (e.style == style && (!best || e.version > best->version)) best = e;
        }
        return best;
    }

    // The bases a transfer between `from` and `to` needs (none for models of their own): each
    // adapter's base, available (not withdrawn, its site not revoked). A base is not a style.
    Result<std::vector<RegistryEntry>> transfer_bases(const RegistryEntry& from,
                                                      const RegistryEntry& to) {
        std::vector<RegistryEntry> bases;
        const std::vector<RegistryEntry> available = available_entries();
        for (const RegistryEntry* entry : {&from, &to}) {
            const std::string name = entry->style + "/" + std::to_string(entry->version);
            if (entry->kind == "base") {
                return Status::invalid_argument(
                    "model " + name +
                    " is a base model, not a style: transfer between its adapters' styles");
            }
            if (entry->kind != "adapter") continue;
            const RegistryEntry* base = find_base_entry(available, *entry);
            if (base == nullptr) {
                return Status::not_found("the base '" + entry->base + "' (digest " +
                                         entry->base_sha256.substr(0, 16) + ") of adapter " + name +
                                         " is not in the registry or is withdrawn");
            }
            const bool known = std::any_of(bases.begin(), bases.end(), [&](const RegistryEntry& b) {
                return b.style == base->style && b.version == base->version;
            });
            if (!known) bases.push_back(*base);
        }
        return bases;
    }

    // The frame rate of `entry`'s motions, from its manifest, read once per version (loop
    // thread); 0 when it cannot be read (the transfer service checks again once it has the model).
    double model_fps(const RegistryEntry& entry) {
        const auto key = std::make_pair(entry.style, entry.version);
        auto known = model_fps_by_version.find(key);
        if (known != model_fps_by_version.end()) return known->second;
        Result<double> fps = model_frame_rate(registry.version_dir(entry.style, entry.version));
        if (!fps.ok()) {
            spdlog::warn("{}", fps.status().message());
            return 0.0;
        }
        model_fps_by_version.emplace(key, *fps);
        return *fps;
    }

    std::optional<std::string> assigned_owner(const std::string& style) {
        Result<StyleAssignments> assigned = styles.get();
        if (!assigned.ok()) return std::nullopt;
        auto it = assigned->assigned.find(style);
        if (it == assigned->assigned.end()) return std::nullopt;
        return it->second;
    }

    // The owner of `style` and why, or nothing when the style is free.
    std::optional<std::pair<std::string, std::string>> owner_of(const std::string& style) {
        std::optional<std::string> assigned = assigned_owner(style);
        std::lock_guard guard(index_mutex);
        return style_owner(style, index, assigned);
    }

    Status check_owner(const std::string& style, const std::string& peer) {
        auto owner = owner_of(style);
        if (owner && owner->first != peer) {
            return Status::permission_denied("style '" + style + "' belongs to site '" +
                                             owner->first + "' (" + owner->second +
                                             "); a site may only publish its own styles");
        }
        return {};
    }

    // ---- ZAP ---------------------------------------------------------------------------------
    net::ZapDecision admit(const net::ZapRequest& request) {
        std::string key = net::curve_key_z85(request.curve_public);
        Result<SiteList> list = sites.get();
        net::ZapDecision decision;
        if (!list.ok()) {
            decision.reason = "allowlist unreadable";
        } else if (const SiteEntry* entry = list->find_curve(key); entry == nullptr) {
            decision.reason = "key is not registered";
        } else if (entry->revoked) {
            decision.reason = "key is revoked";
        } else if (!ledger.admit(entry->name, std::chrono::steady_clock::now())) {
            // Counted from the handshake on, so connections that never send count too.
            decision.temporary = true;
            decision.reason = "max_connections_per_key";
        } else {
            decision.allow = true;
            decision.user_id = entry->name;
            return decision;
        }
        // Counted in memory only: a flood of fresh keys must not cost a record (and an fsync on
        // this thread) per handshake. summarize_refusals() writes one record per interval.
        refusals.add(request.address, decision.reason, key);
        return decision;
    }

    // Writes the summary of refused handshakes when the interval has passed (or `final_summary`,
    // at shutdown) and there were any. Runs on the loop thread.
    void summarize_refusals(bool final_summary) {
        auto now = std::chrono::steady_clock::now();
        if (!final_summary &&
            now - last_refusal_summary < options.limits.refusal_summary_interval) {
            return;
        }
        double seconds = std::chrono::duration<double>(now - last_refusal_summary).count();
        last_refusal_summary = now;
        std::optional<RefusalSummary> summary = refusals.take();
        if (!summary) return;
        json::Object detail = summary->to_detail();
        detail["interval_s"] = std::round(seconds * 10.0) / 10.0;
        std::string reason =
            std::to_string(summary->total) + " handshake(s) refused from " +
            std::to_string(summary->by_address.size() + (summary->other_addresses > 0 ? 1 : 0)) +
            " address(es) in " + std::to_string(std::lround(seconds)) + " s";
        (void)record("", "connect", 0, "", "refused", reason, std::move(detail));
        spdlog::warn("ZAP: {}", reason);
    }

    // ---- connections (loop thread) ---------------------------------------------------------
    // `after` is long enough for a refusal queued just before to leave, short enough to matter.
    void schedule_drop(int fd, std::chrono::milliseconds after = std::chrono::milliseconds(200)) {
        if (fd < 0) return;
        pending_drops.emplace(fd, std::chrono::steady_clock::now() + after);
    }

    // Counts `fd` among `peer`'s connections (matching its handshake's admission); refuses
    // (and drops) one beyond the limit.
    Status admit_connection(const std::string& peer, int fd) {
        if (fd < 0) return {};
        Status counted = ledger.delivered(peer, fd);
        if (!counted.ok()) {
            schedule_drop(fd);
            return counted;
        }
        silent_since.erase(fd);
        return {};
    }

    // A connection went away: forget it and cancel its client's transfers (a running one stops
    // at its next diffusion step, a queued one never starts).
    void connection_closed(int fd) {
        ledger.closed(fd);
        silent_since.erase(fd);
        delivered_bytes.erase(fd);
        pending_drops.erase(fd);
        broker->connection_closed(fd);
        std::lock_guard guard(jobs_mutex);
        auto [begin, end] = connection_jobs.equal_range(fd);
        for (auto it = begin; it != end; ++it) it->second->store(true);
        connection_jobs.erase(begin, end);
    }

    // A message was handed over on its connection.
    void count_delivered(const net::InboundMessage& message) {
        if (message.source_fd < 0) {
            if (!unread_unmeasurable) {
                spdlog::warn(
                    "a message came without its connection's descriptor; the bound "
                    "max_unread_bytes is not enforced from now on");
            }
            unread_unmeasurable = true;
            return;
        }
        auto known = delivered_bytes.find(message.source_fd);
        if (known == delivered_bytes.end()) return;
        known->second += message.total_bytes + message.frame_count * net::kCurveFrameOverhead;
    }

    // Shuts down every connection that has sent more than max_unread_bytes libzmq has not handed
    // over: a message larger than any we accept, still arriving. libzmq delivers a multipart
    // message only once complete and bounds only its frames, so without this one message of
    // many frames is buffered whole before the server sees any of it.
    void bound_unread() {
        message_arriving = false;
        if (unread_unmeasurable) return;
        std::vector<std::pair<uint64_t, int>> unread_by_fd;  // unread bytes, descriptor
        uint64_t total = 0;
        for (const auto& [fd, delivered] : delivered_bytes) {
            std::optional<uint64_t> received = net::tcp_bytes_received(fd);
            if (!received) continue;
            const uint64_t accounted = delivered + net::kCurveHandshakeBytes;
            const uint64_t unread = *received > accounted ? *received - accounted : 0;
            if (unread > kArrivingBytes) message_arriving = true;
            if (unread == 0) continue;
            unread_by_fd.emplace_back(unread, fd);
            total += unread;
        }
        // The largest first: over the per-connection bound, then while all together are over.
        std::sort(unread_by_fd.rbegin(), unread_by_fd.rend());
        for (const auto& [unread, fd] : unread_by_fd) {
            const bool over_one = unread > options.limits.max_unread_bytes;
            const bool over_all = total > options.limits.max_unread_bytes_total;
            if (!over_one && !over_all) break;
            total -= unread;
            net::drop_connection(fd);
            delivered_bytes.erase(fd);  // not looked at again until the descriptor is reused
            const std::optional<std::string> peer = ledger.key_of(fd);
            const std::string reason =
                std::to_string(unread) + " bytes received that are no whole message, over " +
                (over_one ? "max_unread_bytes = " + std::to_string(options.limits.max_unread_bytes)
                          : "max_unread_bytes_total = " +
                                std::to_string(options.limits.max_unread_bytes_total) +
                                " with the other connections") +
                "; the connection is closed before the rest arrives";
            spdlog::warn("{}: {}", peer ? "'" + *peer + "'" : std::string("a connection"), reason);
            // Recorded for a registered peer known on this connection; a connection that never
            // sent a whole message costs no record (it may be anyone who passed the handshake).
            if (peer) (void)record(*peer, "connection", unread, "", "refused", reason);
        }
    }

    // Shuts down connections whose time came, connections that delivered no message within
    // first_message_timeout, and every connection of a key revoked since.
    void sweep_connections() {
        auto now = std::chrono::steady_clock::now();
        for (auto it = pending_drops.begin(); it != pending_drops.end();) {
            if (it->second > now) {
                ++it;
                continue;
            }
            net::drop_connection(it->first);
            it = pending_drops.erase(it);
        }
        if (now - last_revocation_sweep < std::chrono::milliseconds(500)) return;
        last_revocation_sweep = now;
        // Every connection accepted before `instant` that is still silent goes; then no
        // admission older than `instant` can belong to an open connection that is not known by
        // its descriptor (ConnectionLedger).
        const auto instant = now - options.limits.first_message_timeout;
        for (auto it = silent_since.begin(); it != silent_since.end();) {
            if (it->second >= instant) {
                ++it;
                continue;
            }
            spdlog::info(
                "a connection delivered no message within first_message_timeout = {} ms "
                "of being accepted; closed",
                options.limits.first_message_timeout.count());
            net::drop_connection(it->first);
            it = silent_since.erase(it);
        }
        ledger.expire_admissions(instant);
        Result<SiteList> list = sites.get();
        if (!list.ok()) return;
        for (const auto& [peer, fds] : ledger.known_connections()) {
            const SiteEntry* entry = list->find_name(peer);
            if (entry != nullptr && !entry->revoked) continue;
            // A message it sent before the revocation is still answered (refused) first.
            for (int fd : fds) schedule_drop(fd, std::chrono::milliseconds(1000));
        }
    }

    // Removes abandoned uploads on a timer, not only at start (none while a commit runs: the
    // registry thread owns an upload being committed).
    void sweep_uploads() {
        auto now = std::chrono::steady_clock::now();
        if (now - last_upload_sweep < options.limits.upload_sweep_interval) return;
        last_upload_sweep = now;
        {
            std::lock_guard guard(jobs_mutex);
            if (!committing.empty()) return;
        }
        Result<int> removed =
            uploads.clean(std::chrono::hours(options.config.upload_max_age_hours));
        if (!removed.ok()) {
            spdlog::warn("uploads: {}", removed.status().message());
        } else if (*removed > 0) {
            spdlog::info("removed {} abandoned upload(s)", *removed);
        }
    }

    // ---- replies -----------------------------------------------------------------------------
    static std::vector<std::string> error_frames(uint64_t id, const Status& status) {
        net::Reply reply;
        reply.id = id;
        reply.body =
            net::ErrorReply{net::error_code_for(status), net::safe_message(status.message())};
        return net::encode_reply(reply);
    }

    static std::vector<std::string> reply_frames(uint64_t id, net::ReplyBody body,
                                                 std::string_view payload = {}) {
        net::Reply reply;
        reply.id = id;
        reply.body = std::move(body);
        reply.payload = payload;
        return net::encode_reply(reply);
    }

    // ---- the loop thread ---------------------------------------------------------------------
    void handle(zmq::socket_t& router, const net::InboundMessage& message) {
        std::vector<std::string_view> views = message.views();
        uint64_t id = views.empty() ? 0 : net::peek_request_id(views[0]);
        std::string peer = message.user_id.value_or("");
        auto refuse = [&](const std::string& kind, const Status& why, json::Object detail = {}) {
            std::string decision_reason = why.message();
            (void)record(peer, kind, message.total_bytes, message.sha256, "refused",
                         decision_reason, std::move(detail));
            net::send_to(router, message.routing_id, error_frames(id, why));
        };
        // Decode first (bounded), so the record names what was asked for.
        Result<net::Request> request = Status::invalid_argument("");
        if (message.frame_count > net::kMaxFrames ||
            message.total_bytes > options.limits.max_message_bytes) {
            // Over the byte cap its connection goes too: libzmq had to buffer all of it.
            bool too_big = message.total_bytes > options.limits.max_message_bytes;
            if (too_big) schedule_drop(message.source_fd);
            request = Status::invalid_argument(
                "message of " + std::to_string(message.frame_count) + " frames and " +
                std::to_string(message.total_bytes) + " bytes is over the limits (" +
                std::to_string(net::kMaxFrames) +
                " frames, max_message_bytes = " + std::to_string(options.limits.max_message_bytes) +
                " bytes)" + (too_big ? "; the connection is closed" : ""));
        } else {
            request = net::decode_request(views);
        }
        std::string kind =
            request.ok() ? std::string(net::request_kind(request->body)) : "malformed";
        if (peer.empty()) {
            // Cannot happen with the ZAP handler in place; fail closed if it ever does.
            refuse(kind, Status::permission_denied("connection has no authenticated identity"));
            return;
        }
        Result<SiteList> list = sites.get();
        if (!list.ok()) {
            refuse(kind, Status::internal("the coordinator's allowlist is unreadable"));
            return;
        }
        const SiteEntry* me = list->find_name(peer);
        if (me == nullptr || me->revoked) {
            schedule_drop(message.source_fd);
            refuse(kind, Status::permission_denied(
                             "'" + peer + "' is " +
                             (me == nullptr ? std::string("no longer registered")
                                            : "revoked (since " + me->revoked_at + ")")));
            return;
        }
        if (Status admitted = admit_connection(peer, message.source_fd); !admitted.ok()) {
            refuse(kind, admitted);
            return;
        }
        if (me->role == Role::kWorker) {
            broker->on_message(message, peer);  // MDP (common/net/mdp.h), audited there
            return;
        }
        if (!request.ok()) {
            refuse(kind, request.status());
            return;
        }
        std::string role = role_required(request->body);
        if (!role.empty() && role != role_name(me->role)) {
            refuse(kind, Status::permission_denied("'" + peer + "' is registered as a " +
                                                   std::string(role_name(me->role)) + "; " + kind +
                                                   " needs the role " + role));
            return;
        }
        std::visit(
            [&](const auto& body) {
                handle_request(router, message, *request, peer, kind, refuse, body);
            },
            request->body);
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse, const net::PingRequest&) {
        const SiteEntry* me = nullptr;
        Result<SiteList> list = sites.get();
        if (list.ok()) me = list->find_name(peer);
        std::string role = me ? std::string(role_name(me->role)) : "";
        if (!record(peer, kind, message.total_bytes, message.sha256, "accepted", "").ok()) {
            refuse(kind, audit_unavailable());
            return;
        }
        net::send_to(router, message.routing_id,
                     reply_frames(request.id, net::PongReply{peer, role, kServerName}));
    }

    // The head is the record of this request itself, so it covers everything answered before.
    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse, const net::AuditHeadRequest&) {
        Result<audit::Receipt> recorded =
            record(peer, kind, message.total_bytes, message.sha256, "accepted", "");
        if (!recorded.ok()) {
            refuse(kind, audit_unavailable());
            return;
        }
        Result<net::AuditHead> head = make_audit_head(identity, *recorded);
        if (!head.ok()) {
            net::send_to(router, message.routing_id, error_frames(request.id, head.status()));
            return;
        }
        net::send_to(router, message.routing_id,
                     reply_frames(request.id, net::AuditHeadReply{std::move(*head)}));
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse, const net::ListModelsRequest&) {
        net::ModelsReply models;
        for (const RegistryEntry& e : available_entries()) models.models.push_back(e.info());
        json::Object detail;
        detail["models"] = static_cast<int64_t>(models.models.size());
        if (!record(peer, kind, message.total_bytes, message.sha256, "accepted", "", detail).ok()) {
            refuse(kind, audit_unavailable());
            return;
        }
        net::send_to(router, message.routing_id, reply_frames(request.id, std::move(models)));
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse,
                        const net::PublishBeginRequest& begin) {
        json::Object detail;
        detail["style"] = begin.style;
        detail["total_bytes"] = static_cast<int64_t>(begin.total_bytes());
        detail["sha256"] = begin.sha256;
        if (Status owned = check_owner(begin.style, peer); !owned.ok()) {
            refuse(kind, owned, detail);
            return;
        }
        Result<net::UploadReply> reply = uploads.begin(peer, begin);
        if (!reply.ok()) {
            refuse(kind, reply.status(), detail);
            return;
        }
        detail["upload"] = reply->upload;
        detail["received"] = static_cast<int64_t>(reply->received);
        if (!record(peer, kind, message.total_bytes, message.sha256, "accepted",
                    reply->received > 0 ? "resuming a staged upload" : "", detail)
                 .ok()) {
            // A new staging area the log does not show is removed; a resumed one stays staged.
            if (reply->received == 0) uploads.discard(reply->upload);
            refuse(kind, audit_unavailable());
            return;
        }
        net::send_to(router, message.routing_id, reply_frames(request.id, *reply));
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse,
                        const net::PublishChunkRequest& chunk) {
        json::Object detail;
        detail["upload"] = chunk.upload;
        detail["offset"] = static_cast<int64_t>(chunk.offset);
        detail["bytes"] = static_cast<int64_t>(request.payload.size());
        {
            std::lock_guard guard(jobs_mutex);
            if (committing.count(chunk.upload) != 0) {
                refuse(kind,
                       Status::invalid_argument("upload " + chunk.upload +
                                                " is being committed; no more chunks"),
                       detail);
                return;
            }
        }
        Result<net::UploadReply> reply = uploads.write_chunk(peer, chunk, request.payload);
        if (!reply.ok()) {
            refuse(kind, reply.status(), detail);
            return;
        }
        if (!record(peer, kind, message.total_bytes, message.sha256, "accepted", "", detail).ok()) {
            // The staged bytes are not visible anywhere; the peer resends after the refusal and
            // publish-begin tells it where the staged bytes end.
            refuse(kind, audit_unavailable());
            return;
        }
        net::send_to(router, message.routing_id, reply_frames(request.id, *reply));
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t&, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse,
                        const net::PublishCommitRequest& commit) {
        std::lock_guard guard(jobs_mutex);
        if (stopping) {
            refuse(kind,
                   Status::unavailable("the coordinator is shutting down; commit again later"));
            return;
        }
        if (!committing.insert(commit.upload).second) {
            refuse(kind, Status::invalid_argument("upload " + commit.upload +
                                                  " is already being committed"));
            return;
        }
        commit_jobs.push_back(CommitJob{message.routing_id, request.id, peer, commit.upload,
                                        message.total_bytes, message.sha256});
        jobs_cv.notify_all();
        (void)kind;
    }

    template <typename Refuse>
    void handle_request(zmq::socket_t& router, const net::InboundMessage& message,
                        const net::Request& request, const std::string& peer,
                        const std::string& kind, Refuse& refuse,
                        const net::TransferRequest& transfer) {
        json::Object detail;
        detail["from"] = transfer.from_style;
        detail["to"] = transfer.to_style;
        detail["method"] = transfer.method;
        detail["steps"] = transfer.steps;
        detail["motion_bytes"] = static_cast<int64_t>(request.payload.size());
        std::optional<RegistryEntry> from = find_entry(transfer.from_style, transfer.from_version);
        std::optional<RegistryEntry> to = find_entry(transfer.to_style, transfer.to_version);
        for (const auto& [style, version, entry] :
             {std::make_tuple(transfer.from_style, transfer.from_version, from),
              std::make_tuple(transfer.to_style, transfer.to_version, to)}) {
            if (entry) continue;
            if (version == 0) {
                refuse(kind,
                       Status::not_found("no model of style '" + style +
                                         "' in the registry, or all its versions are "
                                         "withdrawn (see list-models)"),
                       detail);
            } else {
                refuse(kind,
                       Status::not_found("no version " + std::to_string(version) + " of style '" +
                                         style + "' in the registry (see list-models)"),
                       detail);
            }
            return;
        }
        detail["from_version"] = from->version;
        detail["to_version"] = to->version;
        for (const RegistryEntry* entry : {&*from, &*to}) {
            std::string withdrawn = withdrawn_reason(*entry);
            if (withdrawn.empty()) continue;
            refuse(kind,
                   Status::not_found(
                       "model " + entry->style + "/" + std::to_string(entry->version) + " is " +
                       (withdrawn.rfind("withdrawn", 0) == 0 ? "" : "unavailable: ") + withdrawn),
                   detail);
            return;
        }
        Result<std::vector<RegistryEntry>> bases = transfer_bases(*from, *to);
        if (!bases.ok()) {
            refuse(kind, bases.status(), detail);
            return;
        }
        // The motion's size before anything is queued, from its BVH header and a count of its
        // frame lines: nothing of it parsed, no model loaded, no worker waited for.
        Result<motion::BvhHeader> header =
            motion::read_bvh_header(request.payload, "the motion sent");
        if (!header.ok()) {
            // The parser's message quotes the motion (joint names): the client hears it, the
            // log keeps a fixed code.
            detail["error"] = std::string(status_code_name(header.status().code()));
            (void)record(peer, kind, message.total_bytes, message.sha256, "refused",
                         "the motion sent is not a valid BVH file", detail);
            net::send_to(router, message.routing_id, error_frames(request.id, header.status()));
            return;
        }
        detail["motion_frames"] = header->frame_lines;
        if (Status fits =
                check_motion_limits(*header, model_fps(*from), options.limits.max_motion_seconds,
                                    options.limits.max_transfer_frames);
            !fits.ok()) {
            refuse(kind, fits, detail);
            return;
        }
        std::unique_lock guard(jobs_mutex);
        if (stopping) {
            guard.unlock();
            refuse(kind, Status::unavailable("the coordinator is shutting down; try again later"),
                   detail);
            return;
        }
        int& mine = client_transfers[peer];
        if (mine >= options.limits.max_transfers_per_client) {
            guard.unlock();
            refuse(
                kind,
                Status::unavailable("'" + peer + "' already has " + std::to_string(mine) +
                                    " transfers running or waiting (max_transfers_per_client = " +
                                    std::to_string(options.limits.max_transfers_per_client) +
                                    "); wait for one to finish"),
                detail);
            return;
        }
        // With workers connected the broker's queue is the one that counts.
        const bool remote = broker->has_workers();
        int waiting = remote ? broker->waiting() : static_cast<int>(transfer_jobs.size());
        int free_workers =
            remote ? broker->idle_workers() : options.config.workers - transfers_running;
        if (waiting - free_workers >= options.config.transfer_queue) {
            guard.unlock();
            refuse(kind,
                   Status::unavailable("all " + std::to_string(options.config.workers) +
                                       " transfer workers are busy and " + std::to_string(waiting) +
                                       " transfers wait; try again later"),
                   detail);
            return;
        }
        Result<audit::Receipt> receipt =
            record(peer, kind, message.total_bytes, message.sha256, "accepted", "", detail);
        if (!receipt.ok()) {
            guard.unlock();
            net::send_to(router, message.routing_id, error_frames(request.id, audit_unavailable()));
            return;
        }
        auto cancelled = std::make_shared<std::atomic<bool>>(false);
        TransferJob job{message.routing_id,
                        request.id,
                        peer,
                        transfer,
                        std::string(request.payload),
                        *from,
                        *to,
                        receipt->seq,
                        message.source_fd,
                        cancelled,
                        {},
                        std::move(*bases)};
        if (message.source_fd >= 0) connection_jobs.emplace(message.source_fd, cancelled);
        ++mine;
        if (remote) {
            guard.unlock();
            broker->submit(std::move(job));
            return;
        }
        transfer_jobs.push_back(std::move(job));
        jobs_cv.notify_all();
    }

    // ---- transfer workers (broker.h) ----------------------------------------------------------
    std::unique_ptr<Broker> make_broker() {
        BrokerOptions broker_options = options.broker;
        broker_options.transfer_deadline = options.limits.transfer_deadline;
        broker_options.max_motion_seconds = options.limits.max_motion_seconds;
        broker_options.max_transfer_frames = options.limits.max_transfer_frames;
        Broker::Hooks hooks;
        hooks.record = [this](const std::string& peer, std::string kind, uint64_t size,
                              std::string sha256, std::string decision, std::string reason,
                              json::Object detail) {
            return record(peer, std::move(kind), size, std::move(sha256), std::move(decision),
                          std::move(reason), std::move(detail));
        };
        hooks.worker_allowed = [this](const std::string& worker) {
            Result<SiteList> list = sites.get();
            if (!list.ok()) return false;
            const SiteEntry* entry = list->find_name(worker);
            return entry != nullptr && !entry->revoked && entry->role == Role::kWorker;
        };
        hooks.run_locally = [this](TransferJob job) {
            std::lock_guard guard(jobs_mutex);
            transfer_jobs.push_front(std::move(job));
            jobs_cv.notify_all();
        };
        hooks.finished = [this](const TransferJob& job) {
            std::lock_guard guard(jobs_mutex);
            release_transfer_locked(job);
        };
        hooks.site_key =
            [this](const std::string& site) -> std::optional<bundle::Ed25519PublicKey> {
            Result<SiteList> list = sites.get();
            if (!list.ok()) return std::nullopt;
            const SiteEntry* entry = list->find_name(site);
            if (entry == nullptr || entry->revoked) return std::nullopt;
            return entry->keys.signing_key;
        };
        hooks.receipt = [this](const TransferJob& job, const audit::Receipt& reply_record,
                               std::string_view output) {
            return make_transfer_receipt(identity, job.peer, job.from, job.to, job.audit_seq,
                                         job.bvh, reply_record, output);
        };
        return std::make_unique<Broker>(broker_options, registry, std::move(hooks));
    }

    // ---- the registry thread -----------------------------------------------------------------
    Outgoing commit(const CommitJob& job) {
        json::Object detail;
        detail["upload"] = job.upload;
        auto refuse = [&](const Status& why) {
            (void)record(job.peer, "publish-commit", job.message_bytes, job.message_sha256,
                         "refused", why.message(), detail);
            return Outgoing{job.routing_id, error_frames(job.request_id, why)};
        };
        Result<StagedBundle> staged = uploads.finish(job.peer, job.upload);
        if (!staged.ok()) return refuse(staged.status());
        // Nothing a site sends is kept unless it is accepted.
        auto discard_and_refuse = [&](const Status& why) {
            uploads.discard(job.upload);
            return refuse(why);
        };
        detail["style"] = staged->plan.declared.style;
        Result<SiteList> list = sites.get();
        if (!list.ok()) return discard_and_refuse(Status::internal("allowlist unreadable"));
        const SiteEntry* me = list->find_name(job.peer);
        if (me == nullptr || me->revoked) {
            return discard_and_refuse(Status::permission_denied("'" + job.peer + "' is revoked"));
        }
        Result<BundleFacts> facts =
            validate_bundle(staged->bundle_dir, job.peer, me->keys.signing_key);
        if (!facts.ok()) return discard_and_refuse(facts.status());
        detail["style"] = facts->style;
        detail["manifest_sha256"] = facts->manifest_sha256;
        detail["weights_sha256"] = facts->weights_sha256;
        detail["published_at"] = facts->published_at;
        detail["dp_epsilon"] = facts->privacy.empty() ? std::string("none") : facts->privacy;
        detail["audit"] = facts->audit.empty() ? std::string("none") : facts->audit;
        if (facts->kind != "style") {
            detail["kind"] = facts->kind;
            detail["base_sha256"] = facts->base_sha256;
            if (!facts->base.empty()) detail["base"] = facts->base;
        }
        PublicationCandidate candidate{
            job.peer,           staged->plan.declared.style, facts->style,
            facts->site,        facts->manifest_sha256,      facts->weights_sha256,
            facts->published_at};
        PublicationContext context;
        std::vector<RegistryEntry> accepted;
        context.assigned_owner = assigned_owner(staged->plan.declared.style);
        {
            std::lock_guard guard(index_mutex);
            accepted = index;
            auto last = last_version.find(staged->plan.declared.style);
            if (last != last_version.end()) context.last_version = last->second;
        }
        context.registry = &accepted;
        context.now_ms = now_ms();
        context.max_clock_skew_ms =
            std::chrono::duration_cast<std::chrono::milliseconds>(options.max_clock_skew).count();
        Result<PublicationDecision> decided = decide_publication(candidate, context);
        if (!decided.ok()) return discard_and_refuse(decided.status());

        RegistryEntry entry;
        entry.style = facts->style;
        entry.version = decided->version;
        entry.site = job.peer;
        entry.manifest_sha256 = facts->manifest_sha256;
        entry.weights_sha256 = facts->weights_sha256;
        entry.weights_bytes = facts->weights_bytes;
        entry.published_at = facts->published_at;
        entry.accepted_at = audit::utc_now();
        entry.upload = job.upload;
        entry.kind = facts->kind;
        entry.base = facts->base;
        entry.base_sha256 = facts->base_sha256;
        detail["version"] = entry.version;
        detail["site"] = job.peer;
        // The record precedes visibility: a version the log does not show never appears. A crash
        // (or a failed rename) after this line leaves a record without a model; its version
        // number stays used.
        Result<audit::Receipt> receipt = record(job.peer, "publish-commit", job.message_bytes,
                                                job.message_sha256, "accepted", "", detail);
        if (!receipt.ok()) {
            uploads.discard(job.upload);
            return Outgoing{job.routing_id, error_frames(job.request_id, audit_unavailable())};
        }
        {
            std::lock_guard guard(index_mutex);
            int64_t& last = last_version[entry.style];
            last = std::max(last, entry.version);
        }
        Result<RegistryEntry> published = registry.publish(entry, staged->bundle_dir);
        if (!published.ok()) {
            spdlog::error("registry: {}", published.status().message());
            uploads.discard(job.upload);
            (void)record(job.peer, "publish-commit", job.message_bytes, job.message_sha256,
                         "failed", "the accepted bundle could not be stored", detail);
            return Outgoing{
                job.routing_id,
                error_frames(job.request_id, Status::internal("cannot store the bundle: " +
                                                              published.status().message()))};
        }
        uploads.discard(job.upload);
        {
            std::lock_guard guard(index_mutex);
            index.push_back(*published);
        }
        net::ReceiptReply reply{published->style,
                                published->version,
                                job.peer,
                                published->manifest_sha256,
                                published->weights_sha256,
                                receipt->seq,
                                receipt->hash,
                                published->accepted_at,
                                ""};
        Result<bundle::Ed25519Signature> signature =
            bundle::ed25519_sign(identity.signing_secret, net::receipt_signed_bytes(reply));
        if (signature.ok()) reply.signature = util::to_hex(*signature);
        spdlog::info("accepted {}/{} from {} (audit record {})", published->style,
                     published->version, job.peer, reply.audit_seq);
        return Outgoing{job.routing_id, reply_frames(job.request_id, reply)};
    }

    Outgoing transfer(const TransferJob& job) {
        json::Object detail;
        detail["from"] = job.from.style + "/" + std::to_string(job.from.version);
        detail["to"] = job.to.style + "/" + std::to_string(job.to.version);
        detail["request_seq"] = job.audit_seq;
        Result<std::string> out = Status::internal("transfer did not run");
        auto deadline = job.deadline != std::chrono::steady_clock::time_point{}
                            ? job.deadline
                            : std::chrono::steady_clock::now() + options.limits.transfer_deadline;
        TransferControl control;
        control.max_motion_seconds = options.limits.max_motion_seconds;
        control.max_transfer_frames = options.limits.max_transfer_frames;
        control.interrupted = [&]() -> Status {
            if (job.cancelled && job.cancelled->load()) {
                return Status::cancelled("the client disconnected; transfer cancelled");
            }
            if (std::chrono::steady_clock::now() > deadline) {
                char limit[32];
                std::snprintf(
                    limit, sizeof(limit), "%.1f",
                    static_cast<double>(options.limits.transfer_deadline.count()) / 1000.0);
                return Status::timeout("the transfer ran past its deadline (transfer_deadline = " +
                                       std::string(limit) +
                                       " s); send a shorter motion or fewer steps");
            }
            return {};
        };
        try {
            if (Status stop = control.interrupted(); !stop.ok()) {
                out = stop;  // cancelled while it waited
            } else {
                out = run_transfer(job.request, job.bvh, job.from, job.to, control);
            }
        } catch (const std::exception& e) {
            out = Status::internal(std::string("transfer failed: ") + e.what());
        }
        if (out.ok() && out->size() > net::kMaxPayloadBytes) {
            out = Status::invalid_argument("the transferred motion is " +
                                           std::to_string(out->size()) +
                                           " bytes, over the reply limit; send a shorter motion");
        }
        if (!out.ok()) {
            // The log gets a fixed code, never the message: a parser's message quotes the
            // client's motion (joint names, values), which must not become permanent.
            detail["error"] = std::string(status_code_name(out.status().code()));
            (void)record(job.peer, "transfer-reply", 0, "", "failed",
                         "transfer failed: " + std::string(status_code_name(out.status().code())),
                         detail);
            return Outgoing{job.routing_id, error_frames(job.request_id, out.status())};
        }
        Result<audit::Receipt> sent = record(job.peer, "transfer-reply", out->size(),
                                             util::sha256_hex(*out), "sent", "", detail);
        if (!sent.ok()) {
            return Outgoing{job.routing_id, error_frames(job.request_id, audit_unavailable())};
        }
        net::TransferReply reply{job.from.version, job.to.version, job.audit_seq, std::nullopt};
        if (job.request.want_receipt) {
            Result<net::TransferReceipt> receipt = make_transfer_receipt(
                identity, job.peer, job.from, job.to, job.audit_seq, job.bvh, *sent, *out);
            if (!receipt.ok()) {
                return Outgoing{job.routing_id, error_frames(job.request_id, receipt.status())};
            }
            reply.receipt = std::move(*receipt);
        }
        return Outgoing{job.routing_id, reply_frames(job.request_id, std::move(reply), *out)};
    }

    // To the loop thread, which forwards it to the peer (the routing id goes first).
    static void push(zmq::socket_t& socket, const Outgoing& outgoing) {
        std::vector<zmq::const_buffer> parts{zmq::buffer(outgoing.routing_id)};
        for (const std::string& frame : outgoing.frames) parts.push_back(zmq::buffer(frame));
        (void)zmq::send_multipart(socket, parts);
    }

    void registry_thread(zmq::context_t& context) {
        zmq::socket_t out(context, zmq::socket_type::push);
        out.set(zmq::sockopt::linger, options.socket.linger_ms);
        out.connect(replies_endpoint);
        while (true) {
            CommitJob job;
            {
                std::unique_lock guard(jobs_mutex);
                jobs_cv.wait(guard, [&] { return stopping || !commit_jobs.empty(); });
                if (commit_jobs.empty()) break;  // stopping and nothing left
                job = std::move(commit_jobs.front());
                commit_jobs.pop_front();
            }
            Outgoing reply;
            try {
                reply = commit(job);
            } catch (const std::exception& e) {
                spdlog::error("commit of {} failed: {}", job.upload, e.what());
                reply = Outgoing{job.routing_id,
                                 error_frames(job.request_id, Status::internal(e.what()))};
            }
            {
                std::lock_guard guard(jobs_mutex);
                committing.erase(job.upload);
            }
            push(out, reply);
        }
        --threads_alive;
    }

    // The client's share and the cancellation flag of a finished (or dropped) job.
    void release_transfer_locked(const TransferJob& job) {
        auto share = client_transfers.find(job.peer);
        if (share != client_transfers.end() && --share->second <= 0) client_transfers.erase(share);
        auto [begin, end] = connection_jobs.equal_range(job.source_fd);
        for (auto it = begin; it != end; ++it) {
            if (it->second == job.cancelled) {
                connection_jobs.erase(it);
                break;
            }
        }
    }

    void worker_thread(zmq::context_t& context) {
        zmq::socket_t out(context, zmq::socket_type::push);
        out.set(zmq::sockopt::linger, options.socket.linger_ms);
        out.connect(replies_endpoint);
        while (true) {
            TransferJob job;
            {
                std::unique_lock guard(jobs_mutex);
                jobs_cv.wait(guard, [&] { return stopping || !transfer_jobs.empty(); });
                if (stopping) break;  // queued transfers are refused by the loop at shutdown
                job = std::move(transfer_jobs.front());
                transfer_jobs.pop_front();
                ++transfers_running;
            }
            Outgoing reply = transfer(job);
            {
                std::lock_guard guard(jobs_mutex);
                --transfers_running;
                release_transfer_locked(job);
            }
            push(out, reply);
        }
        --threads_alive;
    }
};

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() = default;

Result<std::unique_ptr<Server>> Server::open(const ServerOptions& options,
                                             BundleValidator validate_bundle,
                                             TransferHandler run_transfer) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(StorePaths store, open_store(options.store));
    auto impl = std::make_unique<Impl>(options, store);
    impl->validate_bundle = std::move(validate_bundle);
    impl->run_transfer = std::move(run_transfer);
    impl->uploads.set_max_total_bytes(options.limits.max_staging_bytes);
    impl->broker = impl->make_broker();

    impl->lock_fd = ::open(store.serve_lock().c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (impl->lock_fd < 0 || ::flock(impl->lock_fd, LOCK_EX | LOCK_NB) != 0) {
        return Status::unavailable(store.root.string() +
                                   ": another `coordinator serve` is running on this store (" +
                                   store.serve_endpoint().string() + " says where)");
    }
    SB_ASSIGN_OR_RETURN(impl->identity, net::read_secret_identity(store.secret_key()));

    // The audit log: repair a torn tail (recorded), refuse a broken chain.
    SB_ASSIGN_OR_RETURN(bool repaired, audit::repair_torn_tail(store.audit_log()));
    if (repaired) {
        spdlog::warn(
            "audit log: a torn last record (crash mid-append) was moved aside and the "
            "repair recorded; see `coordinator audit report`");
    }
    SB_ASSIGN_OR_RETURN(audit::VerifyReport report,
                        audit::verify_log(store.audit_log(), /*keep_records=*/true));
    if (!report.ok) {
        return Status::corrupt(store.audit_log().string() + ": line " +
                               std::to_string(report.bad_line) + " (seq " +
                               std::to_string(report.bad_seq) + "): " + report.problem +
                               "; refusing to extend a broken audit chain (investigate with "
                               "`coordinator audit verify`)");
    }
    SB_ASSIGN_OR_RETURN(impl->audit, audit::AuditLog::open(store.audit_log()));

    SB_ASSIGN_OR_RETURN(impl->index, impl->registry.scan());
    std::set<std::pair<std::string, int64_t>> recorded;
    for (const audit::Record& r : report.parsed) {
        if ((r.entry.kind != "publish-commit" && r.entry.kind != "registry-recovered") ||
            r.entry.decision != "accepted") {
            continue;
        }
        const json::Value* style = r.entry.detail.find("style") != r.entry.detail.end()
                                       ? &r.entry.detail.at("style")
                                       : nullptr;
        auto version_it = r.entry.detail.find("version");
        if (style && style->is_string() && version_it != r.entry.detail.end() &&
            version_it->second.is_int()) {
            recorded.insert({style->as_string(), version_it->second.as_int()});
        }
    }
    for (const auto& [style, version] : recorded) {
        int64_t& last = impl->last_version[style];
        last = std::max(last, version);
    }
    for (const RegistryEntry& e : impl->index) {
        int64_t& last = impl->last_version[e.style];
        last = std::max(last, e.version);
        if (recorded.count({e.style, e.version}) != 0) continue;
        json::Object detail;
        detail["style"] = e.style;
        detail["version"] = e.version;
        detail["site"] = e.site;
        detail["manifest_sha256"] = e.manifest_sha256;
        detail["weights_sha256"] = e.weights_sha256;
        SB_ASSIGN_OR_RETURN(audit::Receipt receipt,
                            impl->record("coordinator", "registry-recovered", 0, "", "accepted",
                                         "model in the registry without a commit record (a crash "
                                         "between storing it and recording it)",
                                         detail));
        spdlog::warn("audit: recorded {}/{} found without a commit record (record {})", e.style,
                     e.version, receipt.seq);
    }
    SB_ASSIGN_OR_RETURN(
        int removed, impl->uploads.clean(std::chrono::hours(options.config.upload_max_age_hours)));
    if (removed > 0) spdlog::info("removed {} stale upload(s)", removed);
    return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Status Server::run(const std::function<bool()>& should_stop,
                   const std::function<void(const std::string&)>& on_listening) {
    Impl& s = *impl_;
    zmq::context_t context(1);
    // Finite linger everywhere; the context is shut down only after every socket closed.
    SB_ASSIGN_OR_RETURN(std::unique_ptr<net::ZapHandler> zap,
                        net::ZapHandler::start(context, [&s](const net::ZapRequest& request) {
                            return s.admit(request);
                        }));
    zmq::socket_t router(context, zmq::socket_type::router);
    SB_ASSIGN_OR_RETURN(std::string endpoint,
                        net::bind_router(router, s.identity, s.options.bind, s.options.socket));
    // Connection events of the router: which descriptor was accepted or went away, so the loop
    // can count connections per key and cancel the transfers of a client that disconnected.
    const std::string monitor_endpoint = "inproc://sb-server-router-monitor";
    if (zmq_socket_monitor(router.handle(), monitor_endpoint.c_str(),
                           ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED) != 0) {
        return Status::internal(std::string("cannot monitor the router: ") +
                                zmq_strerror(zmq_errno()));
    }
    zmq::socket_t monitor(context, zmq::socket_type::pair);
    monitor.set(zmq::sockopt::linger, 0);
    monitor.connect(monitor_endpoint);
    // Read at every turn of the loop, so monitor_drained_at stays recent.
    auto read_monitor = [&] {
        // Every event read now was sent after the monitor was last found empty; a connection's
        // ACCEPTED event is sent before its handshake starts, so before ZAP admits it.
        const auto sent_after = s.monitor_drained_at;
        while (true) {
            zmq::message_t event_frame;
            const auto looked_at = std::chrono::steady_clock::now();
            if (!monitor.recv(event_frame, zmq::recv_flags::dontwait)) {
                s.monitor_drained_at = looked_at;
                return;
            }
            if (event_frame.more()) {
                zmq::message_t address_frame;
                (void)monitor.recv(address_frame, zmq::recv_flags::dontwait);
            }
            if (event_frame.size() < 6) continue;
            uint16_t event = 0;
            uint32_t fd = 0;
            std::memcpy(&event, event_frame.data(), 2);
            std::memcpy(&fd, static_cast<const char*>(event_frame.data()) + 2, 4);
            // An accepted descriptor is new: whatever was known under that number is gone.
            if (event == ZMQ_EVENT_ACCEPTED || event == ZMQ_EVENT_DISCONNECTED) {
                s.connection_closed(static_cast<int>(fd));
            }
            if (event == ZMQ_EVENT_ACCEPTED) {
                s.delivered_bytes[static_cast<int>(fd)] = 0;
                s.silent_since[static_cast<int>(fd)] = sent_after;
            }
        }
    };
    zmq::socket_t replies(context, zmq::socket_type::pull);
    replies.set(zmq::sockopt::linger, 0);
    s.replies_endpoint = "inproc://sb-server-replies";
    replies.bind(s.replies_endpoint);

    s.broker->attach(&router);
    std::vector<std::thread> threads;
    s.threads_alive = 1 + s.options.config.workers;
    threads.emplace_back([&] { s.registry_thread(context); });
    for (int i = 0; i < s.options.config.workers; ++i) {
        threads.emplace_back([&] { s.worker_thread(context); });
    }

    Status wrote = util::write_file_atomic(s.store.serve_endpoint(), endpoint + "\n");
    if (!wrote.ok()) spdlog::warn("{}", wrote.message());
    spdlog::info("coordinator: serving {} on {} (pid {}) with {} transfer worker(s)",
                 s.store.root.string(), endpoint, ::getpid(), s.options.config.workers);
    if (on_listening) on_listening(endpoint);

    auto forward_replies = [&] {
        while (true) {
            std::vector<zmq::message_t> parts;  // routing id, then the reply's frames
            if (!zmq::recv_multipart(replies, std::back_inserter(parts),
                                     zmq::recv_flags::dontwait)) {
                return;
            }
            std::vector<std::string> frames;
            for (size_t i = 1; i < parts.size(); ++i) frames.push_back(parts[i].to_string());
            net::send_to(router, parts[0].to_string(), frames);
        }
    };

    Status result;
    bool stop_announced = false;
    while (true) {
        bool stop = should_stop();
        if (stop && !stop_announced) {
            stop_announced = true;
            spdlog::info("coordinator: stopping; letting running work finish");
            std::deque<TransferJob> dropped;
            {
                std::lock_guard guard(s.jobs_mutex);
                s.stopping = true;
                dropped.swap(s.transfer_jobs);
                for (const TransferJob& job : dropped) s.release_transfer_locked(job);
            }
            s.jobs_cv.notify_all();
            s.broker->shutdown();
            for (const TransferJob& job : dropped) {
                (void)s.record(job.peer, "transfer-reply", 0, "", "failed",
                               "coordinator shutting down before the transfer started");
                net::send_to(router, job.routing_id,
                             Impl::error_frames(job.request_id,
                                                Status::unavailable("the coordinator is shutting "
                                                                    "down; try again later")));
            }
        }
        if (stop && s.threads_alive.load() == 0) break;
        s.summarize_refusals(/*final_summary=*/false);
        s.sweep_uploads();
        if (!stop) s.broker->tick();
        zmq::pollitem_t items[3] = {{router.handle(), 0, ZMQ_POLLIN, 0},
                                    {replies.handle(), 0, ZMQ_POLLIN, 0},
                                    {monitor.handle(), 0, ZMQ_POLLIN, 0}};
        try {
            // While part of a message is buffered, look again soon (max_unread_bytes).
            zmq::poll(items, 3,
                      s.message_arriving ? std::min(s.options.poll_interval, kArrivingPoll)
                                         : s.options.poll_interval);
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            result = Status::internal(std::string("poll failed: ") + e.what());
            break;
        }
        try {
            // Connection events first, so a message is judged against what is known of its
            // connection.
            read_monitor();
            s.sweep_connections();
            if (items[1].revents & ZMQ_POLLIN) forward_replies();
            if (items[0].revents & ZMQ_POLLIN) {
                // Bounded batch, so replies keep flowing under a flood.
                for (int i = 0; i < 64; ++i) {
                    if ((router.get(zmq::sockopt::events) & ZMQ_POLLIN) == 0) break;
                    net::InboundMessage message = net::receive_message(
                        router, s.options.limits.max_message_bytes, net::mdp::kMaxFrames);
                    if (message.frame_count == 0 && message.routing_id.empty()) break;
                    // A connection's ACCEPTED event was sent long before its first message could
                    // be; read it now if it came after the look above.
                    if (message.source_fd >= 0 && s.delivered_bytes.count(message.source_fd) == 0) {
                        read_monitor();
                    }
                    s.count_delivered(message);
                    s.handle(router, message);
                }
            }
            s.bound_unread();
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            result = Status::internal(std::string("socket failure: ") + e.what());
            break;
        } catch (const std::exception& e) {
            spdlog::error("while handling a message: {}", e.what());
        }
    }
    {
        std::lock_guard guard(s.jobs_mutex);
        s.stopping = true;
    }
    s.jobs_cv.notify_all();
    for (std::thread& t : threads) t.join();
    forward_replies();
    std::error_code ec;
    std::filesystem::remove(s.store.serve_endpoint(), ec);
    zmq_socket_monitor(router.handle(), nullptr, 0);
    monitor.close();
    router.close();
    replies.close();
    zap.reset();  // after the router: no handshake is counted after the last summary
    s.summarize_refusals(/*final_summary=*/true);
    context.shutdown();
    spdlog::info("coordinator: stopped");
    return result;
}

}  // namespace sb::coord
