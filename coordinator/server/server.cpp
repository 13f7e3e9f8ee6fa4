#include "coordinator/server/server.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>
#include <zmq.h>

#include <algorithm>
#include <deque>
#include <thread>
#include <utility>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/net/mdp.h"
#include "common/util/fs.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/broker.h"
#include "coordinator/server/connection_policy.h"
#include "coordinator/server/job_queue.h"
#include "coordinator/server/local_transfer.h"
#include "coordinator/server/publish_commit.h"
#include "coordinator/server/receipts.h"
#include "coordinator/server/registry_index.h"
#include "coordinator/server/replies.h"
#include "coordinator/server/request_handlers.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/uploads.h"

// The server wires its parts together and runs the loop; what each part decides is in its own
// file: connection_policy (handshakes and connections), request_handlers (each message),
// registry_index (what may be listed and transferred), job_queue (the registry and transfer
// threads), publish_commit and local_transfer (their work), broker (transfer workers).
namespace sb::coord {

namespace {

// While a connection has part of a message buffered the loop looks every kArrivingPoll
// instead of every poll_interval (max_unread_bytes).
constexpr std::chrono::milliseconds kArrivingPoll{10};

constexpr const char* kRepliesEndpoint = "inproc://sb-server-replies";

// serve.lock, held while the server lives: one `coordinator serve` per store.
class ServeLock {
public:
    static Result<ServeLock> take(const StorePaths& store) {
        ServeLock lock(::open(store.serve_lock().c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644));
        if (lock.fd_ < 0 || ::flock(lock.fd_, LOCK_EX | LOCK_NB) != 0) {
            return Status::unavailable(store.root.string() +
                                       ": another `coordinator serve` is running on this store (" +
                                       store.serve_endpoint().string() + " says where)");
        }
        return lock;
    }
    ServeLock(ServeLock&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
    ServeLock& operator=(ServeLock&&) = delete;
    ~ServeLock() {
        if (fd_ >= 0) ::close(fd_);
    }

private:
    explicit ServeLock(int fd) : fd_(fd) {}
    int fd_ = -1;
};

BrokerOptions broker_options(const ServerOptions& options) {
    BrokerOptions broker = options.broker;
    broker.transfer_deadline = options.limits.transfer_deadline;
    broker.worker_grace = options.limits.worker_grace;
    broker.worker_recheck_share = options.limits.worker_recheck_share;
    broker.max_motion_seconds = options.limits.max_motion_seconds;
    broker.max_transfer_frames = options.limits.max_transfer_frames;
    return broker;
}

}  // namespace

Status ServerOptions::validate() const {
    if (bind.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--bind must be tcp://HOST:PORT, got '" + bind + "'");
    }
    if (clock == nullptr) return Status::invalid_argument("ServerOptions::clock is not set");
    for (const auto& [flag, names] :
         {std::pair{"--no-workers-for-style", &no_workers_for_styles},
          std::pair{"--no-workers-for-client", &no_workers_for_clients}}) {
        for (const std::string& name : *names) {
            if (!net::is_valid_name(name)) {
                return Status::invalid_argument(std::string(flag) + " " +
                                                net::quote_untrusted(name) +
                                                " is not a valid style or peer name");
            }
        }
    }
    SB_RETURN_IF_ERROR(limits.validate());
    return config.validate();
}

// The parts, in the order they are built (each refers only to those above it).
struct Server::Impl {
    ServerOptions options;
    StorePaths store;
    ServeLock lock;
    net::SecretIdentity identity;
    AuditRecorder audit;
    ReloadingFile<SiteList> sites;
    Registry registry;
    UploadArea uploads;
    RegistryIndex index;
    JobQueues jobs;
    Broker broker;  // transfer workers (broker.h); the loop thread's own
    ConnectionPolicy connections;
    PublishCommitter committer;
    LocalTransferRunner transfers;
    RequestHandlers handlers;
    util::Clock::time_point last_upload_sweep = options.clock->now();

    Impl(const ServerOptions& opts, StorePaths paths, ServeLock serve_lock,
         net::SecretIdentity secret, std::unique_ptr<audit::AuditLog> log,
         BundleValidator validate_bundle, TransferHandler run_transfer)
        : options(opts),
          store(std::move(paths)),
          lock(std::move(serve_lock)),
          identity(std::move(secret)),
          audit(std::move(log)),
          sites(store.sites(), &read_site_list),
          registry(store.models()),
          uploads(store.uploads()),
          index(store, registry, sites),
          broker(broker_options(options), registry, broker_hooks(), *options.clock),
          connections(
              options.limits, sites, audit,
              [this](int fd) {
                  broker.connection_closed(fd);
                  jobs.cancel_connection(fd);
              },
              *options.clock),
          committer(uploads, sites, index, registry, audit, identity, std::move(validate_bundle),
                    options.max_clock_skew, options.limits, *options.clock),
          transfers(options.limits, std::move(run_transfer), audit, identity, *options.clock,
                    [this](const std::string& worker) { return revoke_worker(worker); }),
          handlers({options, sites, index, uploads, connections, jobs, broker, audit, identity}) {
        uploads.set_max_total_bytes(options.limits.max_staging_bytes);
        jobs.set_max_queued_commits(options.limits.max_queued_commits);
    }

    // What the broker needs of the server (each called on the loop thread).
    Broker::Hooks broker_hooks() {
        Broker::Hooks hooks;
        hooks.record = [this](const std::string& peer, std::string kind, uint64_t size,
                              std::string sha256, std::string decision, std::string reason,
                              json::Object detail) {
            return audit.record(peer, std::move(kind), size, std::move(sha256), std::move(decision),
                                std::move(reason), std::move(detail));
        };
        hooks.worker_allowed = [this](const std::string& worker) {
            Result<SiteList> list = sites.get();
            if (!list.ok()) return false;
            const SiteEntry* entry = list->find_name(worker);
            return entry != nullptr && !entry->revoked && entry->role == Role::kWorker;
        };
        hooks.run_locally = [this](TransferJob job) { jobs.queue_transfer_first(std::move(job)); };
        hooks.finished = [this](const TransferJob& job) { jobs.release_transfer(job); };
        hooks.site_key =
            [this](const std::string& site) -> std::optional<bundle::Ed25519PublicKey> {
            Result<SiteList> list = sites.get();
            if (!list.ok()) return std::nullopt;
            const SiteEntry* entry = list->find_name(site);
            if (entry == nullptr || entry->revoked) return std::nullopt;
            return entry->keys.signing_key;
        };
        hooks.receipt = [this](
                            const TransferJob& job, const audit::Receipt& reply_record,
                            std::string_view output, const std::string& worker,
                            const std::string& worker_signature) -> Result<net::TransferReceipt> {
            SB_ASSIGN_OR_RETURN(SiteList list, sites.get());
            const SiteEntry* entry = list.find_name(worker);
            if (entry == nullptr || entry->revoked || entry->role != Role::kWorker) {
                return Status::unavailable("worker '" + worker +
                                           "' is no longer registered; try again");
            }
            return make_transfer_receipt(
                identity, job.peer, job.from, job.to, job.audit_seq, job.bvh, reply_record, output,
                TransferRunner{worker, entry->keys.signing_key, worker_signature});
        };
        return hooks;
    }

    // Revokes the key of a worker whose result failed its check, as `coordinator sites revoke`
    // would: the broker drops it at its next turn (worker_allowed) and its connections close.
    Status revoke_worker(const std::string& worker) {
        SB_ASSIGN_OR_RETURN(SiteEntry entry, revoke_site(store.sites(), worker));
        json::Object detail;
        detail["name"] = worker;
        detail["fingerprint"] = net::fingerprint(entry.keys);
        return audit
            .record("coordinator", "sites-revoke", 0, "", "recorded",
                    "revoked worker '" + worker + "': its result failed the coordinator's re-run",
                    detail)
            .status();
    }

    // Removes abandoned uploads on a timer, not only at start (none while a commit runs: the
    // registry thread owns an upload being committed).
    void sweep_uploads() {
        auto now = options.clock->now();
        if (now - last_upload_sweep < options.limits.upload_sweep_interval) return;
        last_upload_sweep = now;
        if (jobs.any_committing()) return;
        Result<int> removed =
            uploads.clean(std::chrono::hours(options.config.upload_max_age_hours));
        if (!removed.ok()) {
            spdlog::warn("uploads: {}", removed.status().message());
        } else if (*removed > 0) {
            spdlog::info("removed {} abandoned upload(s)", *removed);
        }
    }

    // Shutdown begins: no more work is taken, transfers not started yet are answered, the
    // broker's jobs too; running ones finish.
    void stop_taking_work(zmq::socket_t& router) {
        spdlog::info("coordinator: stopping; letting running work finish");
        std::deque<TransferJob> dropped = jobs.stop();
        broker.shutdown();
        for (const TransferJob& job : dropped) {
            (void)audit.record(job.peer, "transfer-reply", 0, "", "failed",
                               "coordinator shutting down before the transfer started");
            net::send_to(
                router, job.routing_id,
                error_frames(job.request_id, Status::unavailable("the coordinator is shutting "
                                                                 "down; try again later")));
        }
    }
};

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() = default;

Result<std::unique_ptr<Server>> Server::open(const ServerOptions& options,
                                             BundleValidator validate_bundle,
                                             TransferHandler run_transfer) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(StorePaths store, open_store(options.store));
    SB_ASSIGN_OR_RETURN(ServeLock lock, ServeLock::take(store));
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity,
                        net::read_secret_identity(store.secret_key()));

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
    SB_ASSIGN_OR_RETURN(std::unique_ptr<audit::AuditLog> log,
                        audit::AuditLog::open(store.audit_log()));

    auto impl =
        std::make_unique<Impl>(options, store, std::move(lock), std::move(identity), std::move(log),
                               std::move(validate_bundle), std::move(run_transfer));
    SB_RETURN_IF_ERROR(impl->index.load(report.parsed, impl->audit));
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
                            return s.connections.admit(request);
                        }));
    zmq::socket_t router(context, zmq::socket_type::router);
    SB_ASSIGN_OR_RETURN(std::string endpoint,
                        net::bind_router(router, s.identity, s.options.bind, s.options.socket));
    // Connection events of the router: which descriptor was accepted or went away, so the
    // policy can count connections per key and cancel the transfers of a client that left.
    SB_RETURN_IF_ERROR(s.connections.watch(context, router));
    struct Unwatch {  // before the router closes, and before the context, on every path
        ConnectionPolicy& connections;
        zmq::socket_t& router;
        ~Unwatch() { connections.unwatch(router); }
    } unwatch{s.connections, router};
    zmq::socket_t replies(context, zmq::socket_type::pull);
    replies.set(zmq::sockopt::linger, 0);
    replies.bind(kRepliesEndpoint);

    s.broker.attach(&router);
    s.jobs.start(
        context, kRepliesEndpoint, s.options.socket.linger_ms, s.options.config.workers,
        [&s](const CommitJob& job) { return s.committer.commit(job); },
        [&s](const TransferJob& job) { return s.transfers.run(job); });

    Status wrote = util::write_file_atomic(s.store.serve_endpoint(), endpoint + "\n");
    if (!wrote.ok()) spdlog::warn("{}", wrote.message());
    spdlog::info("coordinator: serving {} on {} (pid {}) with {} transfer worker(s)",
                 s.store.root.string(), endpoint, ::getpid(), s.options.config.workers);
    if (on_listening) on_listening(endpoint);

    Status result;
    bool stop_announced = false;
    while (true) {
        bool stop = should_stop();
        if (stop && !stop_announced) {
            stop_announced = true;
            s.stop_taking_work(router);
        }
        if (stop && s.jobs.threads_alive() == 0) break;
        s.connections.summarize_refusals(/*final_summary=*/false);
        s.handlers.summarize(/*final_summary=*/false);
        s.sweep_uploads();
        if (!stop) s.broker.tick();
        zmq::pollitem_t items[3] = {{router.handle(), 0, ZMQ_POLLIN, 0},
                                    {replies.handle(), 0, ZMQ_POLLIN, 0},
                                    {s.connections.events().handle(), 0, ZMQ_POLLIN, 0}};
        try {
            // While part of a message is buffered, look again soon (max_unread_bytes).
            zmq::poll(items, 3,
                      s.connections.message_arriving()
                          ? std::min(s.options.poll_interval, kArrivingPoll)
                          : s.options.poll_interval);
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            result = Status::internal(std::string("poll failed: ") + e.what());
            break;
        }
        try {
            // Connection events first, so a message is judged against what is known of its
            // connection.
            s.connections.read_events();
            s.connections.sweep();
            if (items[1].revents & ZMQ_POLLIN) forward_outgoing(replies, router);
            if (items[0].revents & ZMQ_POLLIN) {
                // Bounded batch, so replies keep flowing under a flood.
                for (int i = 0; i < 64; ++i) {
                    if ((router.get(zmq::sockopt::events) & ZMQ_POLLIN) == 0) break;
                    net::InboundMessage message = net::receive_message(
                        router, s.options.limits.max_message_bytes, net::mdp::kMaxFrames);
                    if (message.frame_count == 0 && message.routing_id.empty()) break;
                    s.connections.delivered(message);
                    s.handlers.handle(router, message);
                }
            }
            s.connections.bound_unread();
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            result = Status::internal(std::string("socket failure: ") + e.what());
            break;
        } catch (const std::exception& e) {
            spdlog::error("while handling a message: {}", e.what());
        }
    }
    s.jobs.join();
    forward_outgoing(replies, router);
    s.handlers.summarize(/*final_summary=*/true);
    std::error_code ec;
    std::filesystem::remove(s.store.serve_endpoint(), ec);
    s.connections.unwatch(router);
    router.close();
    replies.close();
    zap.reset();  // after the router: no handshake is counted after the last summary
    s.connections.summarize_refusals(/*final_summary=*/true);
    context.shutdown();
    spdlog::info("coordinator: stopped");
    return result;
}

}  // namespace sb::coord
