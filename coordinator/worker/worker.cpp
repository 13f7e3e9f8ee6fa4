#include "coordinator/worker/worker.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <future>
#include <memory>
#include <optional>
#include <thread>
#include <vector>
#include <zmq_addon.hpp>

#include "common/bundle/bundle_check.h"
#include "common/net/statements.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/registry.h"

namespace sb::coord {

namespace mdp = net::mdp;
using Clock = std::chrono::steady_clock;

std::filesystem::path cached_model_dir(const std::filesystem::path& cache,
                                       const mdp::ModelRef& model) {
    return cache / model.style / std::to_string(model.version);
}

bool is_cached(const std::filesystem::path& cache, const mdp::ModelRef& model) {
    Result<std::string> manifest = util::read_file(
        cached_model_dir(cache, model) / bundle::kManifestFile, bundle::kMaxBundleManifestBytes);
    return manifest.ok() && util::sha256_hex(*manifest) == model.manifest_sha256;
}

Status store_fetched_model(const std::filesystem::path& cache, const mdp::ModelRef& wanted,
                           const mdp::ModelChunk& facts, std::string_view stream) {
    const std::string name = wanted.style + "/" + std::to_string(wanted.version);
    if (stream.size() != facts.total()) {
        return Status::invalid_argument("model " + name + ": received " +
                                        std::to_string(stream.size()) + " bytes of " +
                                        std::to_string(facts.total()));
    }
    std::string_view manifest = stream.substr(0, facts.manifest_bytes);
    std::string_view signature = stream.substr(facts.manifest_bytes, facts.signature_bytes);
    std::string_view weights = stream.substr(facts.manifest_bytes + facts.signature_bytes);
    const std::string digest = util::sha256_hex(manifest);
    if (digest != wanted.manifest_sha256) {
        return Status::permission_denied(
            "model " + name + ": the coordinator sent a manifest of SHA-256 " + digest +
            " but the job names " + wanted.manifest_sha256 + "; refused, nothing cached");
    }
    Result<std::string> key_bytes = util::from_hex(facts.site_key);
    if (!key_bytes.ok() || key_bytes->size() != 32) {
        return Status::invalid_argument("model " + name + ": malformed site key");
    }
    bundle::Ed25519PublicKey site_key{};
    std::memcpy(site_key.data(), key_bytes->data(), site_key.size());
    Result<bundle::CheckedBundle> checked =
        bundle::check_bundle(manifest, signature, weights, site_key, facts.site);
    if (!checked.ok()) {
        return checked.status().with_prefix("model " + name + " refused, nothing cached");
    }
    if (checked->manifest.style != wanted.style) {
        return Status::permission_denied("model " + name + ": its manifest is of style '" +
                                         checked->manifest.style + "'; refused, nothing cached");
    }
    // Written beside the target, then renamed over it: a crash leaves the old copy or the new one.
    const std::filesystem::path dir = cached_model_dir(cache, wanted);
    SB_RETURN_IF_ERROR(util::ensure_directory(dir.parent_path()));
    const std::filesystem::path staging = util::temporary_sibling(dir);
    std::error_code ec;
    std::filesystem::remove_all(staging, ec);
    SB_RETURN_IF_ERROR(util::ensure_directory(staging));
    SB_RETURN_IF_ERROR(util::write_file_atomic(staging / bundle::kManifestFile, manifest));
    SB_RETURN_IF_ERROR(util::write_file_atomic(staging / bundle::kSignatureFile, signature));
    SB_RETURN_IF_ERROR(util::write_file_atomic(staging / bundle::kWeightsFile, weights));
    std::filesystem::remove_all(dir, ec);
    std::filesystem::rename(staging, dir, ec);
    if (ec)
        return Status::internal("cannot store model " + name + " in " + dir.string() + ": " +
                                ec.message());
    return util::fsync_directory(dir.parent_path());
}

Status WorkerOptions::validate() const {
    if (endpoint.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--connect must be tcp://HOST:PORT, got '" + endpoint +
                                        "'");
    }
    if (cache.empty()) return Status::invalid_argument("the worker needs a model cache directory");
    if (heartbeat_interval.count() <= 0 || liveness < 1 || reconnect_initial.count() <= 0 ||
        reconnect_max < reconnect_initial || models_in_memory < 2) {
        return Status::invalid_argument(
            "worker heartbeat, liveness, reconnect delays and models "
            "in memory must be positive (at least 2 models)");
    }
    return {};
}

namespace {

std::vector<std::string> reply_error(uint64_t id, const Status& status) {
    net::Reply reply;
    reply.id = id;
    reply.body = net::ErrorReply{net::error_code_for(status), net::safe_message(status.message())};
    return net::encode_reply(reply);
}

// One job: its models fetched (if not cached) and verified, then the transfer on a thread.
struct Job {
    std::string token;
    uint64_t request_id = 0;
    mdp::JobHeader header;
    net::TransferRequest request;
    std::string bvh;  // in memory only
    Clock::time_point deadline;
    // The model being fetched: what was asked and what arrived so far.
    std::optional<mdp::ModelRef> fetching;
    std::optional<mdp::ModelChunk> facts;
    std::string stream;
    std::future<std::vector<std::string>> result;  // the reply body, once running
    std::shared_ptr<std::atomic<bool>> abandon = std::make_shared<std::atomic<bool>>(false);
};

class WorkerLoop {
public:
    WorkerLoop(const WorkerOptions& options, const std::function<bool()>& should_stop)
        : options_(options),
          should_stop_(should_stop),
          registry_(options.cache),
          service_(std::make_unique<TransferService>(registry_, options.models_in_memory)) {}

    Status run() {
        SB_RETURN_IF_ERROR(util::ensure_directory(options_.cache));
        std::chrono::milliseconds delay = options_.reconnect_initial;
        while (!should_stop_()) {
            connect();
            const Link link = serve();  // until the link is dead, the broker ends it, or we stop
            const std::optional<std::string> abandoned = abandon_job();
            close_socket();
            if (should_stop_()) break;
            if (link.told_to_disconnect && link.heard_before) {
                // The broker ended a connection that worked (it cancelled our job: its client
                // went away; or it lost track of us): say READY again at once.
                if (abandoned) {
                    spdlog::info(
                        "worker: the coordinator said DISCONNECT while job {} ran (how MDP cancels "
                        "a job: its client went away, or the coordinator is stopping); job "
                        "abandoned, connecting again now",
                        *abandoned);
                } else {
                    spdlog::info(
                        "worker: the coordinator said DISCONNECT (it no longer counts this "
                        "worker as ready); connecting again now");
                }
                delay = options_.reconnect_initial;
                continue;
            }
            if (link.told_to_disconnect) {
                // DISCONNECT as the only answer to READY: the broker refuses us; back off.
                spdlog::warn(
                    "worker: the coordinator at {} answered READY with DISCONNECT (is this key "
                    "registered with --role worker? see its audit log); reconnecting in {} ms",
                    options_.endpoint, delay.count());
            } else {
                if (link.heard_before) delay = options_.reconnect_initial;
                spdlog::warn(
                    "worker: no word from the coordinator at {} for {} heartbeats; "
                    "reconnecting in {} ms",
                    options_.endpoint, options_.liveness, delay.count());
            }
            for (auto waited = std::chrono::milliseconds(0); waited < delay && !should_stop_();
                 waited += std::chrono::milliseconds(50)) {
                std::this_thread::sleep_for(std::chrono::milliseconds(50));
            }
            if (!link.heard_before) delay = std::min(delay * 2, options_.reconnect_max);
        }
        return {};
    }

private:
    void connect() {
        dealer_.emplace(context_, zmq::socket_type::dealer);
        net::ClientOptions client;
        client.endpoint = options_.endpoint;
        client.identity = options_.identity;
        client.coordinator_curve_public = options_.coordinator_curve_public;
        client.socket = options_.socket;
        net::configure_dealer(*dealer_, client);
        // Queue READY until the handshake is done instead of refusing it.
        dealer_->set(zmq::sockopt::immediate, 0);
        dealer_->connect(options_.endpoint);
        send(mdp::encode(
            mdp::WorkerMessage{mdp::Command::kReady, std::string(mdp::kTransferService), "", {}}));
        spdlog::info("worker: connecting to {} (ready for {})", options_.endpoint,
                     mdp::kTransferService);
    }

    void close_socket() {
        if (dealer_) dealer_->close();
        dealer_.reset();
    }

    void send(const std::vector<std::string>& frames) {
        std::vector<zmq::const_buffer> parts;
        for (const std::string& frame : frames) parts.push_back(zmq::buffer(frame));
        (void)zmq::send_multipart(*dealer_, parts);
        heartbeat_at_ = Clock::now() + options_.heartbeat_interval;
    }

    void send_command(mdp::Command command) {
        send(mdp::encode(mdp::WorkerMessage{command, "", "", {}}));
    }

    // Reads one message, keeping at most mdp::kMaxFrames frames (the socket caps each frame).
    std::optional<std::vector<zmq::message_t>> receive() {
        std::vector<zmq::message_t> frames;
        size_t count = 0;
        while (true) {
            zmq::message_t part;
            if (!dealer_->recv(part, zmq::recv_flags::dontwait)) break;
            const bool more = part.more();
            if (++count <= mdp::kMaxFrames) frames.push_back(std::move(part));
            if (!more) break;
        }
        if (count == 0) return std::nullopt;
        if (count > mdp::kMaxFrames) frames.clear();  // over the limit: decode refuses it
        return frames;
    }

    // How a connection ended.
    struct Link {
        bool heard_before = false;        // something came before its end (a job, a heartbeat)
        bool told_to_disconnect = false;  // the broker said DISCONNECT (else: silence or stop)
    };

    // Serves one connection until the broker says DISCONNECT, goes silent, or we stop.
    Link serve() {
        Link link;
        bool heard = false;
        auto last_heard = Clock::now();
        heartbeat_at_ = Clock::now() + options_.heartbeat_interval;
        const auto silence = options_.heartbeat_interval * options_.liveness;
        while (!should_stop_()) {
            zmq::pollitem_t items[1] = {{dealer_->handle(), 0, ZMQ_POLLIN, 0}};
            try {
                zmq::poll(items, 1, std::chrono::milliseconds(20));
            } catch (const zmq::error_t& e) {
                if (e.num() == EINTR) continue;
                throw;
            }
            if (items[0].revents & ZMQ_POLLIN) {
                while (std::optional<std::vector<zmq::message_t>> frames = receive()) {
                    last_heard = Clock::now();
                    if (!handle(*frames)) {
                        link.heard_before = heard || job_ != nullptr;
                        link.told_to_disconnect = true;
                        return link;
                    }
                    heard = true;
                }
            }
            if (job_ && job_->result.valid() &&
                job_->result.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
                std::vector<std::string> body = job_->result.get();
                finish(body);
            }
            const auto now = Clock::now();
            if (now - last_heard > silence) {
                link.heard_before = heard;
                return link;
            }
            if (now >= heartbeat_at_) send_command(mdp::Command::kHeartbeat);
        }
        (void)abandon_job();
        send_command(mdp::Command::kDisconnect);
        link.heard_before = heard;
        return link;
    }

    // False when the connection must be replaced (DISCONNECT).
    bool handle(const std::vector<zmq::message_t>& frames) {
        std::vector<std::string_view> views;
        for (const zmq::message_t& f : frames) {
            views.emplace_back(static_cast<const char*>(f.data()), f.size());
        }
        Result<mdp::Message> decoded = mdp::decode(views);
        if (!decoded.ok()) {
            spdlog::warn("worker: ignored a message from the coordinator: {}",
                         decoded.status().message());
            return true;
        }
        if (auto* client = std::get_if<mdp::ClientMessage>(&*decoded)) {
            on_model(*client);
            return true;
        }
        const mdp::WorkerMessage& message = std::get<mdp::WorkerMessage>(*decoded);
        switch (message.command) {
            case mdp::Command::kRequest:
                on_request(message);
                return true;
            case mdp::Command::kDisconnect:
                return false;  // run() says what it means
            case mdp::Command::kHeartbeat:
                return true;
            default:
                spdlog::warn("worker: ignored {} from the coordinator",
                             mdp::command_name(message.command));
                return true;
        }
    }

    void reply(const std::string& token, const std::vector<std::string>& body) {
        std::vector<std::string_view> parts(body.begin(), body.end());
        send(mdp::encode(mdp::WorkerMessage{mdp::Command::kReply, "", token, parts}));
    }

    void on_request(const mdp::WorkerMessage& message) {
        if (job_) {
            spdlog::warn("worker: a second job while one runs (ignored; MDP is one at a time)");
            return;
        }
        auto job = std::make_unique<Job>();
        job->token = message.job;
        auto refuse = [&](const Status& why) {
            spdlog::warn("worker: job refused: {}", why.message());
            reply(message.job, reply_error(job->request_id, why));
        };
        if (message.body.size() != 3) {
            refuse(Status::invalid_argument("a job is a header, a transfer request and a motion"));
            return;
        }
        Result<mdp::JobHeader> header = mdp::decode_job_header(message.body[0]);
        if (!header.ok()) return refuse(header.status());
        Result<net::Request> request = net::decode_request(std::span(message.body).subspan(1));
        if (!request.ok()) return refuse(request.status());
        job->request_id = request->id;
        const auto* transfer = std::get_if<net::TransferRequest>(&request->body);
        if (transfer == nullptr)
            return refuse(Status::invalid_argument("a job must be a transfer"));
        job->header = *header;
        job->request = *transfer;
        job->bvh = std::string(request->payload);
        job->deadline = Clock::now() + std::chrono::milliseconds(header->deadline_ms);
        spdlog::info("worker: job {} ({}/{} -> {}/{}, {} steps)", job->token, header->from.style,
                     header->from.version, header->to.style, header->to.version, transfer->steps);
        job_ = std::move(job);
        if (options_.on_job) options_.on_job();
        next_step();
    }

    // Fetches the next model the job lacks, or starts the transfer when it has them all. Bases
    // come first: an adapter is checked against its base in the cache.
    void next_step() {
        std::vector<const mdp::ModelRef*> models;
        for (const mdp::ModelRef& base : job_->header.bases) models.push_back(&base);
        models.push_back(&job_->header.from);
        models.push_back(&job_->header.to);
        for (const mdp::ModelRef* model : models) {
            if (is_cached(options_.cache, *model)) continue;
            job_->fetching = *model;
            job_->facts.reset();
            job_->stream.clear();
            spdlog::info("worker: fetching model {}/{} ({})", model->style, model->version,
                         model->manifest_sha256.substr(0, 12));
            send(mdp::encode(mdp::ClientMessage{std::string(mdp::kModelService),
                                                {mdp::encode_model_fetch({*model, 0})}}));
            return;
        }
        job_->fetching.reset();
        start_transfer();
    }

    void on_model(const mdp::ClientMessage& message) {
        if (!job_ || !job_->fetching || message.body.empty()) return;  // stale
        Result<mdp::ModelChunk> chunk = mdp::decode_model_reply(message.body[0]);
        if (!chunk.ok()) return fail(chunk.status());
        const mdp::ModelRef& wanted = *job_->fetching;
        if (chunk->model.style != wanted.style || chunk->model.version != wanted.version ||
            chunk->model.manifest_sha256 != wanted.manifest_sha256 ||
            chunk->offset != job_->stream.size() || message.body.size() != 2 ||
            chunk->offset + message.body[1].size() > chunk->total() ||
            (job_->facts && job_->facts->total() != chunk->total())) {
            return fail(
                Status::invalid_argument("the coordinator sent a model chunk that does not "
                                         "continue the one asked for"));
        }
        job_->facts = *chunk;
        job_->stream.append(message.body[1]);
        if (job_->stream.size() < chunk->total()) {
            send(mdp::encode(
                mdp::ClientMessage{std::string(mdp::kModelService),
                                   {mdp::encode_model_fetch({wanted, job_->stream.size()})}}));
            return;
        }
        Status stored = store_fetched_model(options_.cache, wanted, *job_->facts, job_->stream);
        job_->stream.clear();
        job_->stream.shrink_to_fit();
        if (!stored.ok()) {
            spdlog::error("worker: {}", stored.message());
            return fail(stored);
        }
        // A replaced copy must not be served from memory.
        service_ = std::make_unique<TransferService>(registry_, options_.models_in_memory);
        spdlog::info("worker: model {}/{} verified and cached", wanted.style, wanted.version);
        next_step();
    }

    void start_transfer() {
        Job& job = *job_;
        auto entry = [](const mdp::ModelRef& ref) {
            RegistryEntry e;
            e.style = ref.style;
            e.version = ref.version;
            e.manifest_sha256 = ref.manifest_sha256;
            return e;
        };
        TransferService* service = service_.get();
        job.result = std::async(
            std::launch::async,
            [service, request = job.request, bvh = std::string_view(job.bvh),
             from = entry(job.header.from), to = entry(job.header.to), header = job.header,
             deadline = job.deadline, abandon = job.abandon, id = job.request_id,
             secret = options_.identity.signing_secret]() {
                TransferControl control;
                control.max_motion_seconds = header.max_motion_seconds;
                control.max_transfer_frames = header.max_transfer_frames;
                control.interrupted = [&]() -> Status {
                    if (abandon->load())
                        return Status::cancelled("the worker lost its coordinator");
                    if (Clock::now() > deadline) {
                        return Status::timeout("the transfer ran past its deadline on the worker");
                    }
                    return {};
                };
                Result<std::string> out = Status::internal("transfer did not run");
                try {
                    out = service->run(request, bvh, from, to, control);
                } catch (const std::exception& e) {
                    out =
                        Status::internal(std::string("transfer failed on the worker: ") + e.what());
                }
                if (!out.ok()) return reply_error(id, out.status());
                // Signed with this worker's key, so the coordinator and the client's receipt
                // can tell its result from any other bytes.
                const net::WorkerResult signed_result{header.request_seq,
                                                      util::sha256_hex(bvh),
                                                      from.style,
                                                      from.version,
                                                      to.style,
                                                      to.version,
                                                      util::sha256_hex(*out),
                                                      static_cast<int64_t>(out->size())};
                Result<std::string> signature = net::sign_worker_result(signed_result, secret);
                if (!signature.ok()) return reply_error(id, signature.status());
                net::Reply reply;
                reply.id = id;
                reply.body =
                    net::TransferReply{from.version, to.version, header.request_seq, std::nullopt};
                reply.payload = *out;
                std::vector<std::string> frames = net::encode_reply(reply);
                frames.push_back(std::move(*signature));
                return frames;
            });
    }

    void fail(const Status& why) {
        reply(job_->token, reply_error(job_->request_id, why));
        job_.reset();
    }

    void finish(const std::vector<std::string>& body) {
        reply(job_->token, body);
        spdlog::info("worker: job {} done", job_->token);
        job_.reset();
    }

    // The coordinator is gone, told us to go, or we stop: the job is its to re-queue or answer;
    // ours stops at its next diffusion step and its result is dropped. Returns the abandoned
    // job's token, if there was one.
    std::optional<std::string> abandon_job() {
        if (!job_) return std::nullopt;
        job_->abandon->store(true);
        if (job_->result.valid()) job_->result.wait();
        std::string token = job_->token;
        job_.reset();
        return token;
    }

    const WorkerOptions& options_;
    const std::function<bool()>& should_stop_;
    Registry registry_;  // the cache, laid out like the coordinator's registry
    std::unique_ptr<TransferService> service_;
    zmq::context_t context_{1};
    std::optional<zmq::socket_t> dealer_;
    std::unique_ptr<Job> job_;
    Clock::time_point heartbeat_at_;
};

}  // namespace

Status run_worker(const WorkerOptions& options, const std::function<bool()>& should_stop) {
    SB_RETURN_IF_ERROR(options.validate());
    WorkerLoop loop(options, should_stop);
    return loop.run();
}

}  // namespace sb::coord
