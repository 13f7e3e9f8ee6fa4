// federation_bench: measures what issue 5 asks for, end to end over CURVE on 127.0.0.1:
//   - upload throughput of a bundle of the given preset with random weights of the right shapes
//     (paper: ~200 MB), split into signing, the chunked upload and the commit (validation, fsync,
//     rename);
//   - transfer latency through the coordinator (a client's remote transfer, cold and warm model
//     cache) versus the same transfer_motion called locally on the same models.
// Usage: federation_bench [--upload-preset paper] [--transfer-preset small] [--steps 50]
//        [--frames 150] [--repeats 3] [--method kmcg] [--work DIR]
// Prints one JSON object. Both sides run in this process and share its cores.
#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <iostream>
#include <thread>

#include "common/bundle/bundle_check.h"
#include "common/diffusion/transfer.h"
#include "common/model/denoiser.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/net/uploader.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/log.h"
#include "coordinator/bundle_validation.h"
#include "coordinator/remote_transfer.h"
#include "coordinator/server.h"
#include "coordinator/sites.h"
#include "coordinator/store.h"
#include "coordinator/transfer_service.h"
#include "examples/synth_motion/gait.h"

using namespace sb;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

int64_t now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

struct Config {
    std::string upload_preset = "paper";
    std::string transfer_preset = "small";
    int steps = 50;
    int frames = 150;
    int repeats = 3;
    std::string method = "kmcg";
    std::string work;
};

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
                               peer.identity.public_identity.signing_key, peer.name, now_ms());
}

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values.empty() ? 0.0 : values[values.size() / 2];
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
    options.config.workers = 1;
    coord::Registry registry(store.models());
    coord::TransferService transfers(registry, 4);
    SB_ASSIGN_OR_RETURN(
        std::unique_ptr<coord::Server> server,
        coord::Server::open(options, coord::make_bundle_validator(),
                            [&](const net::TransferRequest& r, std::string_view bvh,
                                const coord::RegistryEntry& from, const coord::RegistryEntry& to) {
                                return transfers.run(r, bvh, from, to);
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
    // ---- upload throughput ----
    {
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
    {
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
                    &config.work);
    std::vector<std::string> args(argv + 1, argv + argc);
    return cli::run("federation_bench", command, args, nullptr, [&] { return run(config); });
}
