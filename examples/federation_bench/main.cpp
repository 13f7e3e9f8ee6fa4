// federation_bench: the federation's costs, end to end over CURVE on 127.0.0.1:
//   - upload throughput of a bundle of the given preset with random weights of the right shapes
//     (paper: ~200 MB), split into signing, the chunked upload and the commit (validation, fsync,
//     rename);
//   - transfer latency through the coordinator (a client's remote transfer, cold and warm model
//     cache) versus the same transfer_motion called locally on the same models.
//   - with --attack instead: the coordinator under attack - a flood of handshakes with
//     fresh unregistered keys while a registered client pings, one message of 64 frames of 8 MiB
//     from a registered key, a motion over the length limit, and a client that disconnects
//     mid-transfer.
//   - with --ping-flood N instead: N pings from one registered key, sent evenly over
//     --flood-seconds S with at most 16 outstanding, while another registered client pings every
//     20 ms: the audit records the flood left, how many were answered or rate limited, and the
//     other client's ping latency (p50, p99, max).
//   - with --workers W instead: transfers per second and p50/p95 latency of C
//     concurrent clients (--concurrency C) when W `coordinator worker` processes run the transfers
//     (W = 0: the coordinator's own --threads).
// Usage: federation_bench [--upload-preset paper] [--transfer-preset small] [--steps 50]
//        [--frames 150] [--repeats 3] [--method kmcg] [--work DIR]
//        federation_bench --attack [--handshakes 5000]
//        federation_bench --ping-flood 100000 [--flood-seconds 60]
//        federation_bench --workers W --concurrency C [--threads N] [--transfer-preset P]
//        [--steps S] [--frames T] [--repeats R] [--coordinator PATH]
// Prints one JSON object. Both sides run in this process and share its cores.
#include <ATen/Parallel.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <torch/torch.h>
#include <zmq.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <thread>
#include <zmq.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/diffusion/transfer.h"
#include "common/model/denoiser.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/net/uploader.h"
#include "common/util/cli.h"
#include "common/util/clock.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/log.h"
#include "coordinator/client/remote_transfer.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/server/server.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "examples/synth_motion/gait.h"

using namespace sb;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

struct Config {
    std::string upload_preset = "paper";
    std::string transfer_preset = "small";
    int steps = 50;
    int frames = 150;
    int repeats = 3;
    std::string method = "kmcg";
    std::string work;
    bool attack = false;      // run the attack measurements instead
    int handshakes = 5000;    // unregistered handshakes of the flood
    int ping_flood = 0;       // > 0: the ping flood measurement with this many pings
    int flood_seconds = 60;   // over this long
    int workers = -1;         // >= 0: the scale-out measurement with this many worker processes
    int concurrency = 1;      // clients transferring at once (scale-out)
    int threads = 1;          // the coordinator's own transfer threads (scale-out)
    std::string coordinator;  // the `coordinator` executable (default: beside this build's)
};

extern "C" char** environ;

// A model directory of `preset` for `style` on the synthetic humanoid: layout and
// standardization from generated walks, freshly initialised weights (seeded).
Status write_model(const std::filesystem::path& dir, const std::string& style,
                   const std::string& preset, uint64_t seed) {
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, motion::make_layout(synth::synth_skeleton()));
    model::Manifest manifest;
    manifest.style = style;
    manifest.layout = layout;
    SB_ASSIGN_OR_RETURN(manifest.architecture,
                        model::preset_config(preset, layout.feature_dim(), layout.condition_dim()));
    std::vector<motion::Clip> clips;
    for (int i = 0; i < 4; ++i) {
        synth::WalkOptions options;
        options.seed = seed;
        options.clip_index = i;
        options.frames = static_cast<int>(manifest.architecture.frames) * 2;
        SB_ASSIGN_OR_RETURN(synth::Walk walk, synth::generate_walk(options));
        SB_ASSIGN_OR_RETURN(motion::EncodedMotion encoded,
                            motion::encode_motion(layout, walk.motion));
        motion::ClipOptions clip_options;
        clip_options.frames = static_cast<int>(manifest.architecture.frames);
        auto sliced = motion::slice_clips(encoded, layout, clip_options, "walk");
        clips.insert(clips.end(), sliced.begin(), sliced.end());
    }
    SB_ASSIGN_OR_RETURN(manifest.standardization, motion::compute_standardization(clips, layout));
    manifest.training = {
        preset, 1, 1, static_cast<int64_t>(seed), static_cast<int64_t>(clips.size()), 1.0, 1.0};
    manifest.weights_sha256 = std::string(64, '0');
    torch::manual_seed(seed);
    model::Denoiser denoiser(manifest.architecture);
    return model::save_model_dir(dir, manifest, model::parameter_tensors(*denoiser));
}

struct Peer {
    std::string name;
    net::SecretIdentity identity;
};

Result<Peer> add_peer(const coord::StorePaths& store, const std::string& name, coord::Role role) {
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::generate_identity());
    SB_RETURN_IF_ERROR(
        coord::add_site(store.sites(), name, role, identity.public_identity).status());
    return Peer{name, identity};
}

Result<bundle::SignedBundle> sign(const std::filesystem::path& dir, const Peer& peer) {
    SB_ASSIGN_OR_RETURN(std::string manifest,
                        util::read_file(dir / bundle::kManifestFile, 1 << 20));
    SB_ASSIGN_OR_RETURN(std::string weights,
                        util::read_file(dir / bundle::kWeightsFile, 4ull << 30));
    return bundle::sign_bundle(manifest, std::move(weights), peer.identity.signing_secret,
                               peer.identity.public_identity.signing_key, peer.name,
                               util::unix_ms(util::Clock::real().wall_now()));
}

// This process's resident set now and at its peak (VmRSS, VmHWM), MiB.
std::pair<double, double> rss_mib() {
    std::ifstream file("/proc/self/status");  // size 0 to stat(): read it as a stream
    std::string status((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
    auto field = [&](const std::string& name) {
        auto at = status.find(name + ":");
        return at == std::string::npos ? 0.0
                                       : std::atof(status.c_str() + at + name.size() + 1) / 1024.0;
    };
    return {field("VmRSS"), field("VmHWM")};
}

int64_t records_of_kind(const coord::StorePaths& store, const std::string& kind,
                        const std::string& error = "") {
    Result<audit::VerifyReport> report = audit::verify_log(store.audit_log(), true);
    if (!report.ok()) return -1;
    int64_t n = 0;
    for (const audit::Record& r : report->parsed) {
        if (r.entry.kind != kind) continue;
        auto it = r.entry.detail.find("error");
        if (!error.empty() && (it == r.entry.detail.end() || !it->second.is_string() ||
                               it->second.as_string() != error)) {
            continue;
        }
        ++n;
    }
    return n;
}

// A raw CURVE DEALER with a monitor, for messages the protocol client would never send.
struct RawDealer {
    zmq::context_t context{1};
    zmq::socket_t socket{context, zmq::socket_type::dealer};
    zmq::socket_t monitor{context, zmq::socket_type::pair};
    RawDealer(const net::SecretIdentity& identity, const std::string& server_key,
              const std::string& endpoint) {
        socket.set(zmq::sockopt::linger, 0);
        socket.set(zmq::sockopt::curve_serverkey, server_key);
        socket.set(zmq::sockopt::curve_publickey, identity.public_identity.curve_public);
        socket.set(zmq::sockopt::curve_secretkey, identity.curve_secret);
        zmq_socket_monitor(socket.handle(), "inproc://bench-raw-monitor", ZMQ_EVENT_DISCONNECTED);
        monitor.set(zmq::sockopt::linger, 0);
        monitor.connect("inproc://bench-raw-monitor");
        socket.connect(endpoint);
    }
    bool disconnected(std::chrono::milliseconds timeout) {
        zmq::pollitem_t item{monitor.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, timeout);
        return (item.revents & ZMQ_POLLIN) != 0;
    }
    // The reply's error message ("" for a reply that is not an error), nullopt on timeout.
    std::optional<std::string> reply_error(std::chrono::milliseconds timeout) {
        zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, timeout);
        if ((item.revents & ZMQ_POLLIN) == 0) return std::nullopt;
        std::vector<std::string> frames;
        while (true) {
            zmq::message_t part;
            (void)socket.recv(part);
            frames.push_back(part.to_string());
            if (!part.more()) break;
        }
        std::vector<std::string_view> views(frames.begin(), frames.end());
        Result<net::Reply> reply = net::decode_reply(views);
        if (!reply.ok()) return reply.status().message();
        if (const auto* error = std::get_if<net::ErrorReply>(&reply->body)) return error->message;
        return std::string();
    }
};

// CPU time this process has used so far (user + system, all threads), ms.
double process_cpu_ms() {
    struct rusage usage {};
    ::getrusage(RUSAGE_SELF, &usage);
    auto ms = [](const timeval& t) {
        return static_cast<double>(t.tv_sec) * 1000.0 + static_cast<double>(t.tv_usec) / 1000.0;
    };
    return ms(usage.ru_utime) + ms(usage.ru_stime);
}

// The machine's 1-minute load average (the bench shares its cores).
double load_average() {
    double load[1] = {0.0};
    return ::getloadavg(load, 1) == 1 ? load[0] : -1.0;
}

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values.empty() ? 0.0 : values[values.size() / 2];
}

double percentile(std::vector<double> values, double p) {
    if (values.empty()) return 0.0;
    std::sort(values.begin(), values.end());
    const size_t rank = static_cast<size_t>(std::ceil(p * static_cast<double>(values.size())));
    return values[std::min(values.size() - 1, rank == 0 ? 0 : rank - 1)];
}

int64_t audit_records(const coord::StorePaths& store) {
    Result<audit::VerifyReport> report = audit::verify_log(store.audit_log(), true);
    return report.ok() ? static_cast<int64_t>(report->parsed.size()) : -1;
}

// --ping-flood: `config.ping_flood` pings from `flooder` spread evenly over flood_seconds (at
// most 16 outstanding), while `other` pings every 20 ms and times each answer.
json::Value measure_ping_flood(const Config& config, const coord::StorePaths& store,
                               const std::string& endpoint, const std::string& server_key,
                               const net::SecretIdentity& flooder,
                               const net::ClientOptions& other) {
    const int64_t records_before = audit_records(store);
    std::atomic<bool> flooding{true};
    std::vector<double> other_ms;
    int other_failures = 0;
    std::thread pings([&] {
        net::Client pinger(other);
        while (flooding) {
            auto sent = Clock::now();
            auto pong = pinger.call(net::PingRequest{}, {}, std::chrono::seconds(5), true);
            if (pong.ok()) {
                other_ms.push_back(seconds_since(sent) * 1000.0);
            } else {
                ++other_failures;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
    });
    RawDealer raw(flooder, server_key, endpoint);
    const std::string ping = net::encode_request({1, net::PingRequest{}, {}})[0];
    int64_t answered = 0;
    int64_t pongs = 0;
    int64_t rate_limited = 0;
    auto take = [&](std::chrono::milliseconds wait) {
        std::optional<std::string> error = raw.reply_error(wait);
        if (!error) return false;
        ++answered;
        if (error->empty()) {
            ++pongs;
        } else if (error->find("rate limited") != std::string::npos) {
            ++rate_limited;
        }
        return true;
    };
    const auto start = Clock::now();
    const double interval_s = config.flood_seconds / static_cast<double>(config.ping_flood);
    for (int64_t i = 0; i < config.ping_flood; ++i) {
        const auto due =
            start + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>(interval_s * static_cast<double>(i)));
        while (Clock::now() < due) {
            if (!take(std::chrono::milliseconds(0))) std::this_thread::yield();
        }
        raw.socket.send(zmq::buffer(ping));
        while (take(i - answered >= 16 ? std::chrono::milliseconds(5000)
                                       : std::chrono::milliseconds(0))) {
        }
    }
    while (answered < config.ping_flood && take(std::chrono::milliseconds(5000))) {
    }
    const double flood_s = seconds_since(start);
    flooding = false;
    pings.join();
    json::Object o;
    o["pings"] = config.ping_flood;
    o["seconds"] = flood_s;
    o["answered"] = answered;
    o["pongs"] = pongs;
    o["rate_limited"] = rate_limited;
    o["audit_records_while_running"] = audit_records(store) - records_before;
    o["other_pings"] = static_cast<int64_t>(other_ms.size());
    o["other_ping_failures"] = other_failures;
    o["other_ping_p50_ms"] = percentile(other_ms, 0.50);
    o["other_ping_p99_ms"] = percentile(other_ms, 0.99);
    o["other_ping_max_ms"] =
        other_ms.empty() ? 0.0 : *std::max_element(other_ms.begin(), other_ms.end());
    o["load_average"] = load_average();
    o["audit_records_before"] = records_before;
    return json::Value(std::move(o));
}

// A `coordinator worker` process, stopped (SIGTERM, then waited for) when this goes away.
class WorkerProcess {
public:
    WorkerProcess(const std::vector<std::string>& argv, const std::filesystem::path& log) {
        std::vector<char*> args;
        for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
        args.push_back(nullptr);
        posix_spawn_file_actions_t actions;
        posix_spawn_file_actions_init(&actions);
        posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                         0644);
        posix_spawn_file_actions_adddup2(&actions, 1, 2);
        if (posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), environ) != 0) pid_ = -1;
        posix_spawn_file_actions_destroy(&actions);
    }
    ~WorkerProcess() {
        if (pid_ <= 0) return;
        ::kill(pid_, SIGTERM);
        int status = 0;
        ::waitpid(pid_, &status, 0);
    }
    WorkerProcess(const WorkerProcess&) = delete;
    WorkerProcess& operator=(const WorkerProcess&) = delete;
    bool started() const { return pid_ > 0; }

private:
    pid_t pid_ = -1;
};

// Scale-out: throughput and latency of `concurrency` clients with `workers` worker processes.
template <typename ClientFor>
Result<json::Value> measure_scale_out(const Config& config, const std::filesystem::path& work,
                                      const coord::StorePaths& store, const std::string& endpoint,
                                      const Peer& site_a, const Peer& site_b,
                                      const net::PublicIdentity& coordinator_key,
                                      const ClientFor& client_for) {
    SB_RETURN_IF_ERROR(write_model(work / "t-source", "neutral", config.transfer_preset, 2));
    SB_RETURN_IF_ERROR(write_model(work / "t-target", "proud", config.transfer_preset, 3));
    for (const auto& [dir, peer] :
         {std::make_pair(work / "t-source", &site_a), std::make_pair(work / "t-target", &site_b)}) {
        SB_ASSIGN_OR_RETURN(bundle::SignedBundle b, sign(dir, *peer));
        net::Client client(client_for(*peer));
        SB_RETURN_IF_ERROR(net::upload_bundle(client, b.style, b.manifest, b.signature, b.weights,
                                              coordinator_key.signing_key)
                               .status());
    }
    std::filesystem::path coordinator = config.coordinator;
    if (coordinator.empty()) {
        // build/examples/federation_bench/federation_bench -> build/coordinator/coordinator
        coordinator =
            std::filesystem::canonical("/proc/self/exe").parent_path().parent_path().parent_path() /
            "coordinator" / "coordinator";
    }
    std::vector<std::unique_ptr<WorkerProcess>> workers;
    for (int w = 0; w < config.workers; ++w) {
        const std::string name = "worker-" + std::to_string(w);
        SB_ASSIGN_OR_RETURN(Peer peer, add_peer(store, name, coord::Role::kWorker));
        SB_RETURN_IF_ERROR(net::write_identity(work, name, peer.identity));
        workers.push_back(std::make_unique<WorkerProcess>(
            std::vector<std::string>{coordinator.string(), "worker", "--connect", endpoint, "--key",
                                     (work / (name + ".key")).string(), "--coordinator-key",
                                     store.public_key().string(), "--cache",
                                     (work / ("cache-" + name)).string(), "--threads", "1"},
            work / (name + ".log")));
        if (!workers.back()->started()) {
            return Status::internal("cannot start " + coordinator.string() +
                                    " (give --coordinator)");
        }
    }
    for (auto deadline = Clock::now() + std::chrono::seconds(120);
         records_of_kind(store, "worker-ready") < config.workers;) {
        if (Clock::now() > deadline) {
            return Status::timeout("the workers did not say READY within 120 s (see " +
                                   work.string() + "/worker-*.log)");
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    synth::WalkOptions walk_options;
    walk_options.seed = 9;
    walk_options.frames = config.frames;
    SB_ASSIGN_OR_RETURN(synth::Walk walk, synth::generate_walk(walk_options));
    SB_ASSIGN_OR_RETURN(std::string bvh, motion::format_bvh(walk.motion));
    // One client key per concurrent client (a client may have 2 transfers at once).
    std::vector<coord::RemoteTransferOptions> clients;
    for (int c = 0; c < config.concurrency; ++c) {
        const std::string name = "bench-client-" + std::to_string(c);
        SB_ASSIGN_OR_RETURN(Peer peer, add_peer(store, name, coord::Role::kClient));
        SB_RETURN_IF_ERROR(net::write_identity(work, name, peer.identity));
        coord::RemoteTransferOptions remote;
        remote.endpoint = endpoint;
        remote.key = work / (name + ".key");
        remote.coordinator_key = store.public_key();
        remote.request.from_style = "neutral";
        remote.request.to_style = "proud";
        remote.request.method = config.method;
        remote.request.steps = config.steps;
        clients.push_back(remote);
    }
    // `rounds` transfers per client, all clients at once; latencies of each, wall time of all.
    auto run_round = [&](int rounds, std::vector<double>& latencies) -> Result<double> {
        std::vector<std::thread> threads;
        std::vector<std::vector<double>> per_client(clients.size());
        std::vector<Status> failures(clients.size());
        auto start = Clock::now();
        for (size_t c = 0; c < clients.size(); ++c) {
            threads.emplace_back([&, c] {
                for (int i = 0; i < rounds; ++i) {
                    auto sent = Clock::now();
                    Result<coord::RemoteTransferResult> result =
                        coord::remote_transfer(clients[c], bvh);
                    if (!result.ok()) {
                        failures[c] = result.status();
                        return;
                    }
                    per_client[c].push_back(seconds_since(sent));
                }
            });
        }
        for (std::thread& t : threads) t.join();
        const double wall = seconds_since(start);
        for (const Status& failure : failures) SB_RETURN_IF_ERROR(failure);
        for (const auto& l : per_client) latencies.insert(latencies.end(), l.begin(), l.end());
        return wall;
    };
    // Warm-up (untimed): every worker fetches and loads both models.
    std::vector<double> warmup;
    const int warm_rounds = std::max(
        1, (2 * std::max(config.workers, 1) + config.concurrency - 1) / config.concurrency);
    SB_RETURN_IF_ERROR(run_round(warm_rounds, warmup).status());
    Result<audit::VerifyReport> before = audit::verify_log(store.audit_log(), true);
    if (!before.ok()) return before.status();
    const size_t records_before = before->parsed.size();
    std::vector<double> latencies;
    SB_ASSIGN_OR_RETURN(double wall, run_round(config.repeats, latencies));
    Result<audit::VerifyReport> after = audit::verify_log(store.audit_log(), true);
    if (!after.ok()) return after.status();
    std::map<std::string, int64_t> ran_on;
    for (size_t i = records_before; i < after->parsed.size(); ++i) {
        const audit::Entry& e = after->parsed[i].entry;
        if (e.kind != "transfer-reply" || e.decision != "sent") continue;
        auto worker = e.detail.find("worker");
        ++ran_on[worker == e.detail.end() ? std::string("coordinator")
                                          : worker->second.as_string()];
    }
    json::Object o;
    o["workers"] = config.workers;
    o["concurrency"] = config.concurrency;
    o["coordinator_threads"] = config.threads;
    o["preset"] = config.transfer_preset;
    o["method"] = config.method;
    o["steps"] = config.steps;
    o["frames"] = config.frames;
    o["transfers"] = static_cast<int64_t>(latencies.size());
    o["wall_s"] = wall;
    o["transfers_per_s"] = static_cast<double>(latencies.size()) / wall;
    o["latency_p50_s"] = percentile(latencies, 0.50);
    o["latency_p95_s"] = percentile(latencies, 0.95);
    json::Object places;
    for (const auto& [place, count] : ran_on) places[place] = count;
    o["ran_on"] = std::move(places);
    return json::Value(std::move(o));
}

Status run(const Config& config) {
    at::set_num_threads(1);
    std::filesystem::path work = config.work.empty()
                                     ? std::filesystem::temp_directory_path() /
                                           ("sb-federation-bench-" + std::to_string(::getpid()))
                                     : std::filesystem::path(config.work);
    std::error_code ec;
    std::filesystem::remove_all(work, ec);
    SB_RETURN_IF_ERROR(util::ensure_directory(work));
    auto store_dir = work / "store";
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator_key, coord::init_store(store_dir));
    coord::StorePaths store{store_dir};
    SB_ASSIGN_OR_RETURN(Peer site_a, add_peer(store, "clinic-a", coord::Role::kSite));
    SB_ASSIGN_OR_RETURN(Peer site_b, add_peer(store, "clinic-b", coord::Role::kSite));
    SB_ASSIGN_OR_RETURN(Peer viewer, add_peer(store, "viewer", coord::Role::kClient));

    // The coordinator, in this process, on real sockets.
    coord::ServerOptions options;
    options.store = store_dir;
    options.bind = "tcp://127.0.0.1:0";
    options.config.workers = config.workers >= 0 ? config.threads : 1;
    // --attack's "many_frames" motion is over this and within max_motion_seconds.
    if (config.attack) options.limits.max_transfer_frames = 4500;
    coord::Registry registry(store.models());
    coord::TransferService transfers(registry, 4);
    SB_ASSIGN_OR_RETURN(
        std::unique_ptr<coord::Server> server,
        coord::Server::open(options, coord::make_bundle_validator(),
                            [&](const net::TransferRequest& r, std::string_view bvh,
                                const coord::RegistryEntry& from, const coord::RegistryEntry& to,
                                const coord::TransferControl& control) {
                                return transfers.run(r, bvh, from, to, control);
                            }));
    std::atomic<bool> stop{false};
    std::string endpoint;
    std::atomic<bool> listening{false};
    Status served;
    std::thread thread([&] {
        served = server->run([&] { return stop.load(); },
                             [&](const std::string& e) {
                                 endpoint = e;
                                 listening = true;
                             });
        listening = true;
    });
    while (!listening) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    auto client_for = [&](const Peer& peer) {
        net::ClientOptions client_options;
        client_options.endpoint = endpoint;
        client_options.identity = peer.identity;
        client_options.coordinator_curve_public = coordinator_key.curve_public;
        return client_options;
    };

    json::Object report;
    if (config.attack) {
        SB_RETURN_IF_ERROR(write_model(work / "t-source", "neutral", "tiny", 2));
        SB_RETURN_IF_ERROR(write_model(work / "t-target", "proud", "tiny", 3));
        for (const auto& [dir, peer] : {std::make_pair(work / "t-source", &site_a),
                                        std::make_pair(work / "t-target", &site_b)}) {
            SB_ASSIGN_OR_RETURN(bundle::SignedBundle b, sign(dir, *peer));
            net::Client client(client_for(*peer));
            SB_RETURN_IF_ERROR(net::upload_bundle(client, b.style, b.manifest, b.signature,
                                                  b.weights, coordinator_key.signing_key)
                                   .status());
        }
        // ---- a flood of fresh unregistered keys while a registered client pings ----
        {
            std::atomic<int> next{0};
            std::atomic<int> refused{0};
            std::atomic<bool> flooding{true};
            std::vector<double> ping_ms;
            int ping_failures = 0;
            auto start = Clock::now();
            std::thread pings([&] {
                net::Client pinger(client_for(viewer));
                while (flooding) {
                    auto sent = Clock::now();
                    auto pong = pinger.call(net::PingRequest{}, {}, std::chrono::seconds(5), true);
                    if (pong.ok()) {
                        ping_ms.push_back(seconds_since(sent) * 1000.0);
                    } else {
                        ++ping_failures;
                    }
                    std::this_thread::sleep_for(std::chrono::milliseconds(20));
                }
            });
            std::vector<std::thread> flood;
            for (int t = 0; t < 4; ++t) {
                flood.emplace_back([&] {
                    while (next++ < config.handshakes) {
                        Result<net::SecretIdentity> stranger = net::generate_identity();
                        if (!stranger.ok()) continue;
                        net::ClientOptions stranger_options =
                            client_for(Peer{"stranger", *stranger});
                        stranger_options.connect_timeout = std::chrono::seconds(10);
                        net::Client client(stranger_options);
                        Result<net::PongReply> pong = client.ping();
                        if (!pong.ok() && pong.status().code() == StatusCode::kPermissionDenied) {
                            ++refused;
                        }
                    }
                });
            }
            for (std::thread& t : flood) t.join();
            double flood_s = seconds_since(start);
            flooding = false;
            pings.join();
            json::Object o;
            o["handshakes"] = config.handshakes;
            o["refused"] = refused.load();
            o["seconds"] = flood_s;
            o["handshakes_per_s"] = config.handshakes / flood_s;
            o["connect_records_while_running"] = records_of_kind(store, "connect");
            o["registered_pings"] = static_cast<int64_t>(ping_ms.size());
            o["registered_ping_failures"] = ping_failures;
            o["registered_ping_median_ms"] = median(ping_ms);
            o["registered_ping_max_ms"] =
                ping_ms.empty() ? 0.0 : *std::max_element(ping_ms.begin(), ping_ms.end());
            report["flood"] = std::move(o);
        }
        // ---- one message of 64 frames of 8 MiB from a registered key ----
        {
            RawDealer raw(site_a.identity, coordinator_key.curve_public, endpoint);
            raw.socket.send(zmq::buffer(net::encode_request({1, net::PingRequest{}, {}})[0]));
            if (!raw.reply_error(std::chrono::seconds(10))) {
                return Status::timeout("the coordinator did not answer the raw site's ping");
            }
            auto [rss_before, peak_before] = rss_mib();
            // One 8 MiB buffer sent 64 times without copies, so this side adds ~8 MiB.
            static const std::string kFrame(8u << 20, 'x');
            std::string header = net::encode_request({2, net::PingRequest{}, {}})[0];
            raw.socket.send(zmq::buffer(header), zmq::send_flags::sndmore);
            for (int i = 0; i < 64; ++i) {
                zmq::message_t frame(const_cast<char*>(kFrame.data()), kFrame.size(), nullptr);
                raw.socket.send(frame,
                                i + 1 < 64 ? zmq::send_flags::sndmore : zmq::send_flags::none);
            }
            // Cut off while it arrives (max_unread_bytes: no reply, the connection closes) or,
            // if the server's loop did not look in time, refused once whole (max_message_bytes).
            auto start = Clock::now();
            std::optional<std::string> error;
            bool dropped = false;
            while (!dropped && Clock::now() < start + std::chrono::seconds(120)) {
                if (!error) error = raw.reply_error(std::chrono::milliseconds(10));
                dropped = raw.disconnected(std::chrono::milliseconds(10));
            }
            double dropped_s = seconds_since(start);
            if (!error) error = raw.reply_error(std::chrono::milliseconds(100));
            int64_t cut_records = records_of_kind(store, "connection");
            auto [rss_after, peak_after] = rss_mib();
            json::Object o;
            o["frames"] = 64;
            o["frame_bytes"] = static_cast<int64_t>(kFrame.size());
            o["refusal"] = error.value_or("(no reply: cut off while arriving)");
            o["cut_while_arriving"] = cut_records > 0;
            o["dropped_after_last_send_s"] = dropped_s;
            o["connection_dropped"] = dropped;
            o["process_rss_before_MiB"] = rss_before;
            o["process_peak_rss_before_MiB"] = peak_before;
            o["process_peak_rss_after_MiB"] = peak_after;
            o["process_rss_after_MiB"] = rss_after;
            report["big_message"] = std::move(o);
        }
        net::TransferRequest request;
        request.from_style = "neutral";
        request.to_style = "proud";
        request.method = "vanilla";
        // ---- motions over the length and the frame limit ----
        // Each on a connection that is up (its handshake is timed apart), so the round trip is
        // the upload and the refusal; CPU time is this process's (client and server).
        auto over_limit = [&](const std::string& name, int frames, double fps,
                              const net::TransferRequest& asked) -> Status {
            synth::WalkOptions walk_options;
            walk_options.seed = 9;
            walk_options.frames = frames;
            walk_options.fps = fps;
            SB_ASSIGN_OR_RETURN(synth::Walk walk, synth::generate_walk(walk_options));
            SB_ASSIGN_OR_RETURN(std::string bvh, motion::format_bvh(walk.motion));
            json::Object o;
            o["frames"] = frames;
            o["fps"] = fps;
            o["bvh_bytes"] = static_cast<int64_t>(bvh.size());
            {
                auto start = Clock::now();
                SB_ASSIGN_OR_RETURN(motion::Motion parsed, motion::parse_bvh(bvh, "walk"));
                o["local_parse_ms"] = seconds_since(start) * 1000.0;
                start = Clock::now();
                SB_RETURN_IF_ERROR(motion::resample(parsed, 30.0).status());
                o["local_resample_ms"] = seconds_since(start) * 1000.0;
                start = Clock::now();
                (void)util::sha256_hex(bvh);
                o["local_sha256_ms"] = seconds_since(start) * 1000.0;
            }
            net::Client client(client_for(viewer));
            auto start = Clock::now();
            SB_RETURN_IF_ERROR(client.ping().status());
            o["connect_and_ping_ms"] = seconds_since(start) * 1000.0;
            const double cpu_before = process_cpu_ms();
            start = Clock::now();
            auto reply = client.call(asked, bvh, std::chrono::seconds(30), false);
            o["round_trip_ms"] = seconds_since(start) * 1000.0;
            o["round_trip_cpu_ms"] = process_cpu_ms() - cpu_before;
            o["refusal"] = reply.ok() ? std::string("(accepted)") : reply.status().message();
            o["load_average_1min"] = load_average();
            report[name] = std::move(o);
            return {};
        };
        // The floor: the same upload refused before its motion is looked at (no such style).
        net::TransferRequest unknown = request;
        unknown.to_style = "no-such-style";
        SB_RETURN_IF_ERROR(over_limit("unknown_style", 9600, 30.0, unknown));
        // 320 s at 30 fps: over max_motion_seconds (300 s).
        SB_RETURN_IF_ERROR(over_limit("long_motion", 9600, 30.0, request));
        // 175 s at 40 fps: within max_motion_seconds, 5250 frames once resampled to the models'
        // 30 fps; over max_transfer_frames, which this bench's server sets to 4500.
        SB_RETURN_IF_ERROR(over_limit("many_frames", 7000, 40.0, request));
        // ---- a client that disconnects mid-transfer ----
        {
            synth::WalkOptions walk_options;
            walk_options.seed = 10;
            walk_options.frames = 600;
            SB_ASSIGN_OR_RETURN(synth::Walk walk, synth::generate_walk(walk_options));
            SB_ASSIGN_OR_RETURN(std::string bvh, motion::format_bvh(walk.motion));
            // One diffusion step of this motion, measured locally: a 2-step transfer is 4 steps.
            SB_ASSIGN_OR_RETURN(model::LoadedModel source,
                                model::load_model_dir(store.models() / "neutral" / "1"));
            SB_ASSIGN_OR_RETURN(model::LoadedModel target,
                                model::load_model_dir(store.models() / "proud" / "1"));
            diffusion::TransferOptions local;
            local.method = diffusion::TransferMethod::kVanilla;
            local.steps = 10;
            auto local_start = Clock::now();
            SB_RETURN_IF_ERROR(diffusion::transfer_motion(diffusion::style_model(source),
                                                          diffusion::style_model(target),
                                                          walk.motion, local)
                                   .status());
            double step_ms = seconds_since(local_start) * 1000.0 / (2.0 * local.steps);

            request.steps = 1000;
            int64_t cancelled_before = records_of_kind(store, "transfer-reply", "cancelled");
            int64_t requests_before = records_of_kind(store, "transfer");
            auto raw = std::make_unique<RawDealer>(viewer.identity, coordinator_key.curve_public,
                                                   endpoint);
            std::vector<std::string> frames = net::encode_request({3, request, bvh});
            raw->socket.send(zmq::buffer(frames[0]), zmq::send_flags::sndmore);
            raw->socket.send(zmq::buffer(frames[1]), zmq::send_flags::none);
            auto wait_until = Clock::now() + std::chrono::seconds(30);
            while (records_of_kind(store, "transfer") == requests_before &&
                   Clock::now() < wait_until) {
                std::this_thread::sleep_for(std::chrono::milliseconds(10));
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(500));  // it is diffusing
            auto hung_up = Clock::now();
            raw.reset();
            // Watch the log's bytes (parsing it on every poll would be slower than a step).
            auto cancelled_in_log = [&] {
                std::ifstream log(store.audit_log());
                std::string text((std::istreambuf_iterator<char>(log)),
                                 std::istreambuf_iterator<char>());
                size_t n = 0;
                for (size_t at = text.find("\"error\":\"cancelled\""); at != std::string::npos;
                     at = text.find("\"error\":\"cancelled\"", at + 1)) {
                    ++n;
                }
                return static_cast<int64_t>(n);
            };
            while (cancelled_in_log() == cancelled_before &&
                   Clock::now() < hung_up + std::chrono::seconds(60)) {
                std::this_thread::sleep_for(std::chrono::milliseconds(2));
            }
            json::Object o;
            o["diffusion_step_ms"] = step_ms;
            o["worker_freed_after_hangup_ms"] = seconds_since(hung_up) * 1000.0;
            o["cancelled"] =
                records_of_kind(store, "transfer-reply", "cancelled") > cancelled_before;
            report["disconnect"] = std::move(o);
        }
    }
    const bool flood = config.ping_flood > 0;
    if (flood) {
        report["ping_flood"] =
            measure_ping_flood(config, store, endpoint, coordinator_key.curve_public,
                               site_a.identity, client_for(viewer));
    }
    const bool scale_out = config.workers >= 0;
    if (scale_out) {
        SB_ASSIGN_OR_RETURN(report["scale_out"],
                            measure_scale_out(config, work, store, endpoint, site_a, site_b,
                                              coordinator_key, client_for));
    }
    // ---- upload throughput ----
    if (!config.attack && !scale_out && !flood) {
        auto dir = work / ("upload-" + config.upload_preset);
        auto start = Clock::now();
        SB_RETURN_IF_ERROR(write_model(dir, "stomp", config.upload_preset, 1));
        double write_s = seconds_since(start);
        start = Clock::now();
        SB_ASSIGN_OR_RETURN(bundle::SignedBundle b, sign(dir, site_a));
        double sign_s = seconds_since(start);
        uint64_t total = b.manifest.size() + b.signature.size() + b.weights.size();
        net::Client client(client_for(site_a));
        net::UploadOptions upload;
        Clock::time_point chunks_done;
        upload.progress = [&](uint64_t received, uint64_t all) {
            if (received == all) chunks_done = Clock::now();
        };
        start = Clock::now();
        SB_ASSIGN_OR_RETURN(net::UploadResult result,
                            net::upload_bundle(client, b.style, b.manifest, b.signature, b.weights,
                                               coordinator_key.signing_key, upload));
        double total_s = seconds_since(start);
        double chunks_s = std::chrono::duration<double>(chunks_done - start).count();
        json::Object o;
        o["preset"] = config.upload_preset;
        o["bundle_bytes"] = static_cast<int64_t>(total);
        o["chunk_bytes"] = static_cast<int64_t>(upload.chunk_bytes);
        o["make_model_s"] = write_s;
        o["sign_and_local_check_s"] = sign_s;
        o["chunks_s"] = chunks_s;
        o["commit_s"] = total_s - chunks_s;
        o["upload_and_commit_s"] = total_s;
        o["chunks_MB_per_s"] = static_cast<double>(total) / 1e6 / chunks_s;
        o["end_to_end_MB_per_s"] = static_cast<double>(total) / 1e6 / total_s;
        o["version"] = result.receipt.version;
        report["upload"] = std::move(o);
    }
    // ---- transfer latency ----
    if (!config.attack && !scale_out && !flood) {
        SB_RETURN_IF_ERROR(write_model(work / "t-source", "neutral", config.transfer_preset, 2));
        SB_RETURN_IF_ERROR(write_model(work / "t-target", "proud", config.transfer_preset, 3));
        for (const auto& [dir, peer] : {std::make_pair(work / "t-source", &site_a),
                                        std::make_pair(work / "t-target", &site_b)}) {
            SB_ASSIGN_OR_RETURN(bundle::SignedBundle b, sign(dir, *peer));
            net::Client client(client_for(*peer));
            SB_RETURN_IF_ERROR(net::upload_bundle(client, b.style, b.manifest, b.signature,
                                                  b.weights, coordinator_key.signing_key)
                                   .status());
        }
        synth::WalkOptions walk_options;
        walk_options.seed = 9;
        walk_options.frames = config.frames;
        SB_ASSIGN_OR_RETURN(synth::Walk walk, synth::generate_walk(walk_options));
        SB_ASSIGN_OR_RETURN(std::string bvh, motion::format_bvh(walk.motion));

        coord::RemoteTransferOptions remote;
        remote.endpoint = endpoint;
        remote.key = work / "viewer.key";
        SB_RETURN_IF_ERROR(net::write_identity(work, "viewer", viewer.identity));
        remote.coordinator_key = store.public_key();
        remote.request.from_style = "neutral";
        remote.request.to_style = "proud";
        remote.request.method = config.method;
        remote.request.steps = config.steps;
        std::vector<double> remote_s;
        double cold_s = 0;
        std::string remote_bvh;
        for (int i = 0; i <= config.repeats; ++i) {
            auto start = Clock::now();
            SB_ASSIGN_OR_RETURN(coord::RemoteTransferResult result,
                                coord::remote_transfer(remote, bvh));
            remote_bvh = std::move(result.bvh);
            if (i == 0) {
                cold_s = seconds_since(start);  // includes loading both models into the cache
            } else {
                remote_s.push_back(seconds_since(start));
            }
        }
        SB_ASSIGN_OR_RETURN(model::LoadedModel source,
                            model::load_model_dir(store.models() / "neutral" / "1"));
        SB_ASSIGN_OR_RETURN(model::LoadedModel target,
                            model::load_model_dir(store.models() / "proud" / "1"));
        SB_ASSIGN_OR_RETURN(motion::Motion input, motion::parse_bvh(bvh, "walk"));
        diffusion::TransferOptions local_options;
        SB_ASSIGN_OR_RETURN(local_options.method, diffusion::parse_transfer_method(config.method));
        local_options.steps = config.steps;
        std::vector<double> local_s;
        std::string local_bvh;
        for (int i = 0; i < config.repeats; ++i) {
            auto start = Clock::now();
            SB_ASSIGN_OR_RETURN(
                motion::Motion out,
                diffusion::transfer_motion(
                    {"neutral", source.denoiser, &source.layout, &source.standardization},
                    {"proud", target.denoiser, &target.layout, &target.standardization}, input,
                    local_options));
            SB_ASSIGN_OR_RETURN(local_bvh, motion::format_bvh(out));
            local_s.push_back(seconds_since(start));
        }
        json::Object o;
        o["preset"] = config.transfer_preset;
        o["method"] = config.method;
        o["steps"] = config.steps;
        o["frames"] = config.frames;
        o["repeats"] = config.repeats;
        o["remote_cold_s"] = cold_s;
        o["remote_warm_median_s"] = median(remote_s);
        o["local_median_s"] = median(local_s);
        o["remote_overhead_ms"] = (median(remote_s) - median(local_s)) * 1000.0;
        o["remote_equals_local"] = remote_bvh == local_bvh;  // same bytes, as the tests require
        report["transfer"] = std::move(o);
    }
    stop = true;
    thread.join();
    SB_RETURN_IF_ERROR(served);
    if (flood) {
        // The summaries are written at shutdown (the interval, 60 s, may not have passed).
        json::Object& o = report["ping_flood"].as_object();
        o["audit_records_after_stop"] = audit_records(store) - o["audit_records_before"].as_int();
    }
    if (config.attack) {
        // The flood's summary is written at shutdown (the interval, 60 s, did not pass).
        report["flood"].as_object()["connect_records_after_stop"] =
            records_of_kind(store, "connect");
    }
    std::filesystem::remove_all(work, ec);
    std::cout << json::dump_pretty(report);
    return {};
}

}  // namespace

int main(int argc, char** argv) {
    util::init_logging("warn");
    Config config;
    cli::Command command(
        "federation_bench [--upload-preset P] [--transfer-preset P] [--steps S] [--frames T] "
        "[--repeats N] [--method vanilla|kmcg] [--work DIR]",
        "Upload throughput of a bundle and transfer latency through the coordinator vs local, "
        "over CURVE on 127.0.0.1 (in one process; both sides share this machine's cores).");
    command
        .add_string("--upload-preset", "P", "preset of the uploaded bundle (default paper)",
                    &config.upload_preset)
        .add_string("--transfer-preset", "P", "preset of the transfer models (default small)",
                    &config.transfer_preset)
        .add_int("--steps", "S", "DDIM steps (default 50)", &config.steps, 1, 1000)
        .add_int("--frames", "T", "frames of the transferred motion (default 150)", &config.frames,
                 8, 100000)
        .add_int("--repeats", "N", "timed repeats (default 3)", &config.repeats, 1, 100)
        .add_string("--method", "M", "vanilla or kmcg (default kmcg)", &config.method)
        .add_string("--work", "DIR", "scratch directory (default a fresh one under /tmp)",
                    &config.work)
        .add_flag("--attack", "measure the coordinator under attack instead", &config.attack)
        .add_int("--handshakes", "N", "unregistered handshakes of --attack's flood (default 5000)",
                 &config.handshakes, 1, 1000000)
        .add_int("--ping-flood", "N",
                 "measure N pings from one registered key instead, while another pings",
                 &config.ping_flood, 0, 10000000)
        .add_int("--flood-seconds", "S", "spread --ping-flood's pings over S seconds (default 60)",
                 &config.flood_seconds, 1, 3600)
        .add_int("--workers", "W",
                 "measure scale-out instead: W `coordinator worker` "
                 "processes (0: the coordinator's own threads)",
                 &config.workers, 0, 64)
        .add_int("--concurrency", "C", "clients transferring at once with --workers (default 1)",
                 &config.concurrency, 1, 64)
        .add_int("--threads", "N",
                 "the coordinator's own transfer threads with --workers "
                 "(default 1)",
                 &config.threads, 1, 64)
        .add_string("--coordinator", "PATH",
                    "the coordinator executable for --workers (default: "
                    "this build's)",
                    &config.coordinator);
    std::vector<std::string> args(argv + 1, argv + argc);
    return cli::run("federation_bench", command, args, nullptr, [&] { return run(config); });
}
