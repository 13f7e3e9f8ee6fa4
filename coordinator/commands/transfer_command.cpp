// coordinator transfer: style transfer of one BVH motion between two styles of the model store.
//
//   coordinator transfer --store DIR --from A --to B --motion IN.bvh --out OUT.bvh
//   coordinator transfer --connect tcp://HOST:PORT --key FILE --coordinator-key FILE
//       --from A --to B --motion IN.bvh --out OUT.bvh
//       [--method vanilla|projection|kmcg] [--steps S] [--keyframes K] [--alpha A]
//       [--blend B] [--keyframe-restyle W] [--content C] [--renoise T] [--invert-to T]
//       [--path-guidance G]
//       [--seed S]
//       [--version V | --from-version V --to-version V] [--threads T] [--timeout S] [--json]
//
// Local (--store): the models are read from DIR/models/<style>/<version>/
// (coordinator/model_store.h), under the rule `serve` applies (withdrawn versions and those of
// revoked sites are not used: coordinator/store/withdrawals.h), the motion's header is checked
// against the reader's bounds and the source model's skeleton before anything else is read, and
// the transfer runs in this process (diffusion::transfer_motion, the function the server runs
// for remote requests).
// Remote (--connect): the motion goes to a running `coordinator serve` over CURVE with this
// client's key (registered with --role client), which runs the same function on its registry's
// models (coordinator/remote_transfer.h); the result is the local transfer's, byte for byte, when
// both use the same models, options and LibTorch thread count.
// The output is BVH on the input's skeleton at 30 fps, as long as the input, replaced atomically
// (a failure leaves an existing OUT.bvh as it was). --json prints one object on stdout:
//   {"from": {"style", "version"}, "to": {"style", "version"}, "method", "steps", "keyframes",
//    "alpha", "blend_frames", "keyframe_restyle", "content", "renoise_time", "invert_time" and
//    "path_guidance" (local), "seed", "frames_in", "fps_in", "frames_out", "fps_out", "seconds",
//    "output", "keyframe_frames" (the output's frames projection and KMCG pinned; [] for vanilla)}
// and, for a remote transfer, "coordinator" (the endpoint) and "audit_seq" (the coordinator's
// audit record of the request).
#include "coordinator/commands/transfer_command.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>

#include "common/diffusion/transfer.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/motion/motion_size.h"
#include "common/net/protocol.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "coordinator/client/remote_transfer.h"
#include "coordinator/commands/bulk_transfer.h"
#include "coordinator/commands/commands.h"
#include "coordinator/commands/transfer_flags.h"
#include "coordinator/store/model_store.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {

Status TransferCommandOptions::validate() const {
    if (!store.empty() && remote()) {
        return Status::invalid_argument(
            "--store and --connect exclude each other: --store DIR transfers here with the "
            "store's models, --connect tcp://HOST:PORT asks a running coordinator; give one");
    }
    if (store.empty() && !remote()) {
        return Status::invalid_argument(
            "give --store DIR (transfer here) or --connect tcp://HOST:PORT --key FILE "
            "--coordinator-key FILE (ask a running coordinator)");
    }
    if (remote()) {
        if (connect.rfind("tcp://", 0) != 0) {
            return Status::invalid_argument("--connect must be tcp://HOST:PORT, got '" + connect +
                                            "'");
        }
        if (key.empty() || coordinator_key.empty()) {
            return Status::invalid_argument(
                "--connect needs --key FILE (this client's site.key from site_trainer keygen, "
                "registered with sites add --role client) and --coordinator-key FILE (the "
                "coordinator's STORE/keys/coordinator.pub)");
        }
        if (threads_given) {
            return Status::invalid_argument(
                "--threads applies to local transfers; a coordinator's LibTorch threads are "
                "set by `coordinator serve --torch-threads`");
        }
        if (options.alpha > 1000) {
            return Status::invalid_argument("--alpha must be at most 1000 for --connect");
        }
        if (options.seed > static_cast<uint64_t>(INT64_MAX)) {
            return Status::invalid_argument("--seed must be at most " + std::to_string(INT64_MAX) +
                                            " for --connect");
        }
    } else if (!key.empty() || !coordinator_key.empty() || !receipt_path.empty()) {
        return Status::invalid_argument(
            "--key, --coordinator-key and --receipt are for --connect; a --store transfer "
            "needs no keys and gets no receipt");
    } else if (coordinator_only) {
        return Status::invalid_argument(
            "--coordinator-only is for --connect; a --store transfer runs here, on no worker");
    }
    SB_RETURN_IF_ERROR(check_style_name(from_style).with_prefix("--from"));
    SB_RETURN_IF_ERROR(check_style_name(to_style).with_prefix("--to"));
    SB_RETURN_IF_ERROR(diffusion::parse_transfer_method(method).status());
    return options.validate();
}

namespace {

struct LoadedStyle {
    StoredModel stored;
    model::LoadedModel model;
};

Result<LoadedStyle> load_style(StoredModel stored) {
    const std::string& style = stored.style;
    SB_ASSIGN_OR_RETURN(
        model::LoadedModel loaded,
        model::load_model_dir(
            stored.dir, [models = coord::models_dir_of(stored.dir)](const model::AdapterRecord& r) {
                return coord::find_base_dir(models, r.base, r.base_sha256);
            }));
    if (loaded.manifest.style != style) {
        return Status::corrupt(stored.dir.string() + ": manifest says style '" +
                               loaded.manifest.style + "', but the store files it under '" + style +
                               "'");
    }
    return LoadedStyle{std::move(stored), std::move(loaded)};
}

// The frames a transfer pins (projection, KMCG): the keyframes transfer_motion picks on the
// input at the output's frame rate, so they are frames of the output. Vanilla pins none.
Result<std::vector<int>> pinned_keyframes(const motion::Motion& input, double fps,
                                          const std::string& method,
                                          const diffusion::TransferOptions& options) {
    SB_ASSIGN_OR_RETURN(diffusion::TransferMethod parsed, diffusion::parse_transfer_method(method));
    if (parsed == diffusion::TransferMethod::kVanilla) return std::vector<int>{};
    motion::Motion at_rate = input;
    if (std::abs(input.fps - fps) > 1e-9) {
        SB_ASSIGN_OR_RETURN(at_rate, motion::resample(input, fps));
    }
    return diffusion::motion_keyframes(at_rate, options.keyframes, options.min_gap);
}

json::Value model_json(const std::string& style, int64_t version) {
    json::Object o;
    o["style"] = style;
    o["version"] = version;
    return o;
}

Result<TransferReport> run_local_transfer(const TransferCommandOptions& config) {
    at::set_num_threads(config.threads);
    SB_ASSIGN_OR_RETURN(diffusion::TransferMethod method,
                        diffusion::parse_transfer_method(config.method));
    diffusion::TransferOptions options = config.options;
    options.method = method;
    const int64_t from_version = config.from_version != 0 ? config.from_version : config.version;
    const int64_t to_version = config.to_version != 0 ? config.to_version : config.version;
    // Withdrawn versions and those of revoked sites are not used, as `serve` refuses them.
    SB_ASSIGN_OR_RETURN(StoredModel from,
                        find_available_model(config.store, config.from_style, from_version));
    SB_ASSIGN_OR_RETURN(StoredModel to,
                        find_available_model(config.store, config.to_style, to_version));
    // The motion's bounds and skeleton from its header, before its frame lines are parsed or any
    // weights load.
    SB_RETURN_IF_ERROR(read_transfer_header(config.motion_path, from).status());
    SB_ASSIGN_OR_RETURN(LoadedStyle source, load_style(std::move(from)));
    SB_ASSIGN_OR_RETURN(LoadedStyle target, load_style(std::move(to)));
    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::read_bvh(config.motion_path));

    const auto start = std::chrono::steady_clock::now();
    std::optional<util::ProgressMeter> meter;
    std::string phase;
    auto progress = [&](std::string_view now, int done, int total) {
        if (phase != now) {
            phase = std::string(now);
            meter.emplace(phase, total);
        }
        meter->update(done);
    };
    SB_ASSIGN_OR_RETURN(
        motion::Motion output,
        diffusion::transfer_motion(diffusion::style_model(source.model),
                                   diffusion::style_model(target.model), input, options, progress));
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    SB_RETURN_IF_ERROR(motion::write_bvh(config.out_path, output));

    TransferReport report;
    report.from_style = source.stored.style;
    report.from_version = source.stored.version;
    report.to_style = target.stored.style;
    report.to_version = target.stored.version;
    report.method = std::string(diffusion::transfer_method_name(method));
    report.options = options;
    report.frames_in = input.frames();
    report.fps_in = input.fps;
    report.frames_out = output.frames();
    report.fps_out = output.fps;
    report.seconds = seconds;
    report.output = config.out_path;
    SB_ASSIGN_OR_RETURN(report.keyframe_frames,
                        pinned_keyframes(input, output.fps, report.method, options));
    return report;
}

Result<TransferReport> run_remote_transfer(const TransferCommandOptions& config) {
    // The reader's bounds from the header, streamed from the file before it is read whole: a file
    // over them is refused here, not by the coordinator after the upload.
    SB_RETURN_IF_ERROR(motion::read_bvh_header(std::filesystem::path(config.motion_path)).status());
    std::error_code ec;
    const uint64_t bytes = std::filesystem::file_size(config.motion_path, ec);
    if (!ec && bytes > net::kMaxPayloadBytes) {
        return Status::invalid_argument(config.motion_path + ": " + std::to_string(bytes) +
                                        " bytes; a remote transfer takes at most " +
                                        std::to_string(net::kMaxPayloadBytes) +
                                        " (split the motion, or transfer locally with --store)");
    }
    SB_ASSIGN_OR_RETURN(std::string bvh,
                        util::read_file(config.motion_path, net::kMaxPayloadBytes));
    // Checked here so that a bad file is named with its line, before anything is sent.
    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::parse_bvh(bvh, config.motion_path));
    RemoteTransferOptions remote;
    remote.endpoint = config.connect;
    remote.key = config.key;
    remote.coordinator_key = config.coordinator_key;
    remote.timeout = std::chrono::seconds(config.timeout_s);
    net::TransferRequest& request = remote.request;
    request.from_style = config.from_style;
    request.to_style = config.to_style;
    request.method = config.method;
    request.steps = config.options.steps;
    request.keyframes = config.options.keyframes;
    request.alpha = config.options.alpha;
    request.seed = static_cast<int64_t>(config.options.seed);
    request.from_version = config.from_version != 0 ? config.from_version : config.version;
    request.to_version = config.to_version != 0 ? config.to_version : config.version;
    request.coordinator_only = config.coordinator_only;
    // Sent only when given, so that otherwise the coordinator's defaults apply.
    if (config.blend_given) request.blend_frames = config.options.blend_frames;
    if (config.restyle_given) request.keyframe_restyle = config.options.keyframe_restyle;
    if (config.content_given) request.content = config.options.content;
    if (config.renoise_given) request.renoise_time = config.options.renoise_time;
    if (config.invert_given) request.invert_time = config.options.invert_time;
    if (config.guidance_given) request.path_guidance = config.options.path_guidance;

    spdlog::info("transfer {} -> {} on {} ({} frames at {} fps)", config.from_style,
                 config.to_style, config.connect, input.frames(), input.fps);
    const auto start = std::chrono::steady_clock::now();
    SB_ASSIGN_OR_RETURN(RemoteTransferResult result, remote_transfer(remote, bvh));
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    // Never write what is not a motion, whoever sent it.
    SB_ASSIGN_OR_RETURN(motion::Motion output,
                        motion::parse_bvh(result.bvh, "the coordinator's reply"));
    SB_RETURN_IF_ERROR(
        util::write_file_atomic(config.out_path, result.bvh, util::FileAccess::kOwnerOnly));
    if (!config.receipt_path.empty()) {
        SB_RETURN_IF_ERROR(util::write_file_atomic(
            config.receipt_path, json::dump_pretty(net::transfer_receipt_to_json(result.receipt))));
    }

    TransferReport report;
    report.from_style = config.from_style;
    report.from_version = result.from_version;
    report.to_style = config.to_style;
    report.to_version = result.to_version;
    report.method = config.method;
    report.options = config.options;
    report.frames_in = input.frames();
    report.fps_in = input.fps;
    report.frames_out = output.frames();
    report.fps_out = output.fps;
    report.seconds = seconds;
    report.output = config.out_path;
    // The coordinator picks them with the request's keyframe rate and the default gap.
    SB_ASSIGN_OR_RETURN(report.keyframe_frames,
                        pinned_keyframes(input, output.fps, report.method, config.options));
    report.remote = true;
    report.coordinator = config.connect;
    report.audit_seq = result.audit_seq;
    report.worker = result.receipt.worker;
    return report;
}

}  // namespace

Result<TransferReport> run_transfer(const TransferCommandOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    return options.remote() ? run_remote_transfer(options) : run_local_transfer(options);
}

void print(const TransferReport& report, bool json, std::ostream& out) {
    const diffusion::TransferOptions& options = report.options;
    if (json) {
        json::Object o;
        o["from"] = model_json(report.from_style, report.from_version);
        o["to"] = model_json(report.to_style, report.to_version);
        o["method"] = report.method;
        o["steps"] = options.steps;
        o["keyframes"] = options.keyframes;
        o["alpha"] = options.alpha;
        if (!report.remote) {
            o["blend_frames"] = options.blend_frames;
            o["keyframe_restyle"] = options.keyframe_restyle;
            o["content"] = options.content;
            o["renoise_time"] = options.renoise_time;
            o["invert_time"] = options.invert_time;
            o["path_guidance"] = options.path_guidance;
        }
        o["seed"] = static_cast<int64_t>(options.seed);
        o["frames_in"] = report.frames_in;
        o["fps_in"] = report.fps_in;
        o["frames_out"] = report.frames_out;
        o["fps_out"] = report.fps_out;
        o["seconds"] = report.seconds;
        o["output"] = report.output;
        json::Array keyframes;
        for (int frame : report.keyframe_frames) keyframes.push_back(frame);
        o["keyframe_frames"] = std::move(keyframes);
        if (report.remote) {
            o["coordinator"] = report.coordinator;
            o["audit_seq"] = report.audit_seq;
            o["ran_on"] =
                report.worker.empty() ? std::string("coordinator") : "worker " + report.worker;
        }
        out << json::dump(o) << "\n";
        return;
    }
    out << "wrote " << report.output << ": " << report.frames_out << " frames at " << report.fps_out
        << " fps, " << report.from_style << " v" << report.from_version << " -> " << report.to_style
        << " v" << report.to_version << ", " << report.method << ", " << options.steps << " steps, "
        << util::format_duration(report.seconds);
    if (report.remote) {
        out << " (coordinator " << report.coordinator << ", audit record " << report.audit_seq;
        if (!report.worker.empty()) out << ", ran on worker " << report.worker;
        out << ")";
    }
    out << "\n";
}

int transfer_command(const std::vector<std::string>& args) {
    if (is_bulk_transfer(args)) return bulk_transfer_command(args);  // --batch MANIFEST.csv
    TransferCommandOptions config;
    bool json = false;
    cli::Command command(
        "coordinator transfer (--store DIR | --connect tcp://HOST:PORT --key FILE "
        "--coordinator-key FILE) --from STYLE --to STYLE --motion IN.bvh --out OUT.bvh [options]",
        "Transfers a BVH motion of any length from one style to another with the two styles' "
        "models: DDIM inversion with the source model, decoding with the target model, keyframes "
        "kept by KMCG. The output is on the input's skeleton at 30 fps, as long as the input. "
        "With --store the transfer runs here on the store's models; with --connect a running "
        "coordinator runs it on its registry's models (the motion travels encrypted; the key "
        "must be registered with --role client). With --batch MANIFEST.csv --out DIR it restyles "
        "a list of motions resumably (see `coordinator transfer --batch --help`).");
    command
        .add_string("--store", "DIR", "model store (DIR/models/<style>/<version>/): transfer here",
                    &config.store)
        .add_string("--connect", "tcp://HOST:PORT", "a coordinator's endpoint: transfer there",
                    &config.connect)
        .add_string("--key", "FILE", "with --connect: this client's site.key (site_trainer keygen)",
                    &config.key)
        .add_string("--coordinator-key", "FILE",
                    "with --connect: the coordinator's public key (STORE/keys/coordinator.pub)",
                    &config.coordinator_key)
        .add_string("--receipt", "FILE",
                    "with --connect: save the coordinator's signed receipt (check it later with "
                    "`coordinator audit verify --expect FILE`)",
                    &config.receipt_path)
        .add_int("--timeout", "S", "with --connect: seconds to wait for the result (default 600)",
                 &config.timeout_s, 1, 86400)
        .add_flag("--coordinator-only",
                  "with --connect: run on the coordinator's own threads, never on a transfer "
                  "worker (which would see the motion)",
                  &config.coordinator_only)
        .add_string("--from", "STYLE", "style of the input motion", &config.from_style, true)
        .add_string("--to", "STYLE", "style to transfer to", &config.to_style, true)
        .add_string("--motion", "IN.bvh", "input motion", &config.motion_path, true)
        .add_string("--out", "OUT.bvh", "output motion (replaced atomically)", &config.out_path,
                    true)
        .add_string("--method", "M", "vanilla, projection or kmcg (default " + config.method + ")",
                    &config.method);
    add_transfer_flags(command, &config.options);
    command
        .add_int("--version", "V", "model version of both styles (default: latest)",
                 &config.version, int64_t{1})
        .add_int("--from-version", "V", "model version of the source style", &config.from_version,
                 int64_t{1})
        .add_int("--to-version", "V", "model version of the target style", &config.to_version,
                 int64_t{1})
        .add_int("--threads", "T",
                 "LibTorch threads of a local transfer (default 1: fastest on 2 cores)",
                 &config.threads, 1, 64)
        .add_flag("--json", "print the result as one JSON object", &json);
    return cli::run(
        "coordinator", command, args,
        [&]() -> Status {
            config.threads_given = command.given("--threads");
            config.blend_given = command.given("--blend");
            config.restyle_given = command.given("--keyframe-restyle");
            config.content_given = command.given("--content");
            config.renoise_given = command.given("--renoise");
            config.invert_given = command.given("--invert-to");
            config.guidance_given = command.given("--path-guidance");
            return config.validate();
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(TransferReport report, run_transfer(config));
            print(report, json);
            return {};
        });
}

}  // namespace sb::coord
