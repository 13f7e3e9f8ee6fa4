// site_trainer bench: training and transfer timings of a preset on random data of its shape
// (docs/benchmarks.md); the transfer part is common/diffusion/transfer_bench.h, the concurrent
// transfers of --transfer-batch common/diffusion/batched_bench.h.
#include "site_trainer/bench_command.h"

#include <ATen/Parallel.h>
#include <sys/resource.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>

#include "common/diffusion/batched_bench.h"
#include "common/diffusion/transfer_bench.h"
#include "common/model/model_dir.h"
#include "common/motion/features.h"
#include "common/motion/rotation.h"
#include "common/util/cli.h"
#include "common/util/json.h"
#include "site_trainer/commands.h"
#include "site_trainer/text_format.h"
#include "site_trainer/train_command.h"
#include "site_trainer/trainer.h"

namespace sb::site {

namespace {

constexpr int kDdimSteps = 50;

// A 22-joint humanoid (F = 7 + 6 * 21 + 4 contacts = 137, C = 3): the benchmark's data shape.
motion::Skeleton bench_skeleton() {
    using motion::Channel;
    motion::Skeleton s;
    auto add = [&](const std::string& name, const std::string& parent, motion::Vec3 offset) {
        motion::Joint j;
        j.name = name;
        j.parent = parent.empty() ? -1 : s.find(parent);
        j.offset = offset;
        j.channels = {Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
        s.joints.push_back(j);
    };
    add("Hips", "", {0, 0.95, 0});
    s.joints[0].channels.insert(s.joints[0].channels.begin(),
                                {Channel::kXposition, Channel::kYposition, Channel::kZposition});
    add("Spine", "Hips", {0, 0.1, 0});
    add("Spine1", "Spine", {0, 0.12, 0});
    add("Spine2", "Spine1", {0, 0.12, 0});
    add("Neck", "Spine2", {0, 0.12, 0});
    add("Head", "Neck", {0, 0.1, 0});
    for (const char* side : {"Left", "Right"}) {
        const double x = std::string(side) == "Left" ? 1.0 : -1.0;
        const std::string p(side);
        add(p + "Shoulder", "Spine2", {0.05 * x, 0.1, 0});
        add(p + "Arm", p + "Shoulder", {0.12 * x, 0, 0});
        add(p + "ForeArm", p + "Arm", {0.28 * x, 0, 0});
        add(p + "Hand", p + "ForeArm", {0.25 * x, 0, 0});
        add(p + "UpLeg", "Hips", {0.09 * x, -0.05, 0});
        add(p + "Leg", p + "UpLeg", {0, -0.42, 0});
        add(p + "Foot", p + "Leg", {0, -0.42, 0});
        add(p + "ToeBase", p + "Foot", {0, -0.05, 0.13});
    }
    return s;
}

double peak_rss_mb() {
    rusage usage{};
    ::getrusage(RUSAGE_SELF, &usage);
    return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

double process_cpu_ms() {
    timespec ts{};
    ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

double current_rss_mb() {
    std::ifstream statm("/proc/self/statm");
    long pages = 0, resident = 0;
    statm >> pages >> resident;
    return static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / (1 << 20);
}

// Transfer timings (common/diffusion/transfer_bench.h): encode_ms (50-step DDIM
// inversion of one clip), decode_vanilla_ms and decode_kmcg_ms (50-step decodings), with a
// frozen eval-mode model of the preset.
Status add_transfer_timings(BenchReport& out, const model::DenoiserConfig& architecture) {
    model::Denoiser trained(architecture);
    SB_ASSIGN_OR_RETURN(
        model::Denoiser frozen,
        model::make_frozen_denoiser(architecture, model::parameter_tensors(*trained)));
    SB_ASSIGN_OR_RETURN(diffusion::TransferBench timings,
                        diffusion::bench_transfer(frozen, kDdimSteps));
    out.encode_ms = timings.encode_ms;
    out.decode_vanilla_ms = timings.decode_vanilla_ms;
    out.decode_kmcg_ms = timings.decode_kmcg_ms;
    return {};
}

// A walk on the bench skeleton: the root moves forward turning slowly, every joint swings
// with its own phase (the transfer's cost does not depend on the poses).
motion::Motion bench_walk(const motion::Skeleton& skeleton, int frames, double phase) {
    motion::Motion m;
    m.skeleton = skeleton;
    m.fps = 30.0;
    double x = 0.0, z = 0.0;
    for (int t = 0; t < frames; ++t) {
        const double time = t / m.fps;
        const double heading = 0.2 * time + phase;
        x += std::sin(heading) * 1.2 / m.fps;
        z += std::cos(heading) * 1.2 / m.fps;
        m.root_position.push_back({x, 0.95 + 0.02 * std::sin(4.0 * time + phase), z});
        for (int j = 0; j < skeleton.size(); ++j) {
            m.local_rotation.push_back(
                j == 0 ? motion::quat_from_heading(heading)
                       : motion::quat_from_axis_angle(
                             {1, 0, 0}, 0.4 * std::sin(2.0 * time + 0.7 * j + phase)));
        }
    }
    motion::make_sign_continuous(m);
    return m;
}

// Identity statistics for a layout: the bench's random features are their own standardized units.
motion::Standardization identity_standardization(const motion::FeatureLayout& layout) {
    motion::Standardization s;
    s.feature_mean.assign(static_cast<size_t>(layout.feature_dim()), 0.0f);
    s.feature_std.assign(static_cast<size_t>(layout.feature_dim()), 1.0f);
    s.condition_mean.assign(static_cast<size_t>(layout.condition_dim()), 0.0f);
    s.condition_std.assign(static_cast<size_t>(layout.condition_dim()), 1.0f);
    return s;
}
}  // namespace

Status BenchOptions::validate() const {
    SB_RETURN_IF_ERROR(model::preset_config(preset, 1, 1).status());
    return diffusion::parse_transfer_method(transfer_method).status();
}

// --transfer-batch C: C transfers at once between two random models of the preset, each alone
// on its thread and then step-batched (common/diffusion/batched_bench.h).
Result<TransferBatchBenchReport> run_transfer_batch_bench(const BenchOptions& config) {
    SB_RETURN_IF_ERROR(config.validate());
    at::set_num_threads(config.threads);
    const motion::Skeleton skeleton = bench_skeleton();
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, motion::make_layout(skeleton));
    SB_ASSIGN_OR_RETURN(
        model::DenoiserConfig architecture,
        model::preset_config(config.preset, layout.feature_dim(), layout.condition_dim()));
    // Identity standardization: the random models see the raw features as they are.
    const motion::Standardization standardization = identity_standardization(layout);
    std::vector<model::Denoiser> models;
    for (uint64_t seed : {1, 2}) {
        torch::manual_seed(seed);
        model::Denoiser fresh(architecture);
        SB_ASSIGN_OR_RETURN(
            model::Denoiser frozen,
            model::make_frozen_denoiser(architecture, model::parameter_tensors(*fresh)));
        models.push_back(frozen);
    }
    const diffusion::StyleModel source{"source", models[0], &layout, &standardization};
    const diffusion::StyleModel target{"target", models[1], &layout, &standardization};
    const int frames =
        config.transfer_frames > 0 ? config.transfer_frames : static_cast<int>(architecture.frames);
    std::vector<motion::Motion> inputs;
    for (int i = 0; i < config.transfer_batch; ++i) {
        inputs.push_back(bench_walk(skeleton, frames, 0.3 * i));
    }
    diffusion::TransferOptions options;
    SB_ASSIGN_OR_RETURN(options.method, diffusion::parse_transfer_method(config.transfer_method));
    options.steps = kDdimSteps;
    diffusion::BatchOptions batching;
    // Every window of every transfer in one call; guided decoding runs 2 rows per window.
    batching.max_batch =
        2 * config.transfer_batch *
        static_cast<int>(diffusion::plan_windows(frames, architecture.frames,
                                                 std::max<int64_t>(1, architecture.frames / 3))
                             .count());
    batching.torch_threads = config.threads;
    batching.queue_delay_ms = config.transfer_delay_ms;
    SB_ASSIGN_OR_RETURN(diffusion::ConcurrentTransferBench bench,
                        diffusion::bench_concurrent_transfers(source, target, inputs, options,
                                                              config.transfer_batch,
                                                              config.transfer_rounds, batching));
    TransferBatchBenchReport report;
    report.preset = config.preset;
    report.threads = config.threads;
    report.frames = frames;
    report.ddim_steps = kDdimSteps;
    report.method = config.transfer_method;
    report.rounds = config.transfer_rounds;
    report.max_batch = batching.max_batch;
    report.queue_delay_ms = batching.queue_delay_ms;
    report.bench = bench;
    return report;
}

Result<BenchReport> run_bench(const BenchOptions& config) {
    SB_RETURN_IF_ERROR(config.validate());
    at::set_num_threads(config.threads);
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, motion::make_layout(bench_skeleton()));
    SB_ASSIGN_OR_RETURN(
        model::DenoiserConfig architecture,
        model::preset_config(config.preset, layout.feature_dim(), layout.condition_dim()));
    const int repeats = config.repeats > 0 ? config.repeats : (config.preset == "tiny" ? 20 : 5);

    torch::manual_seed(0);
    const int64_t clips = config.batch * 2;
    auto features = torch::randn({clips, architecture.frames, architecture.feature_dim});
    auto condition = torch::randn({clips, architecture.frames, architecture.condition_dim});
    // What `train` runs: its default losses, the position loss's forward kinematics on the
    // bench skeleton with identity statistics (the random features are its standardized units).
    TrainerOptions options = train_defaults();
    options.batch = config.batch;
    SB_ASSIGN_OR_RETURN(BodyPositions positions,
                        BodyPositions::make(layout, identity_standardization(layout)));
    Trainer trainer(architecture, options, features, condition, {}, positions);
    trainer.step();  // warm-up: allocations, OpenBLAS buffers
    trainer.step();
    const double rss_after_warmup = current_rss_mb();
    std::vector<double> step_ms, step_cpu_ms;
    for (int i = 0; i < repeats; ++i) {
        const double cpu_start = process_cpu_ms();
        auto start = std::chrono::steady_clock::now();
        trainer.step();
        step_ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
        step_cpu_ms.push_back(process_cpu_ms() - cpu_start);
    }
    const double rss_growth = current_rss_mb() - rss_after_warmup;

    // DP-SGD on exactly `batch` units (sample rate 1, so every step holds all of them; the
    // accounting does not matter here): per-unit norms, clipping, noise.
    std::vector<double> dp_ms, dp_cpu_ms;
    if (config.dp) {
        TrainerOptions dp_options = options;
        dp_options.dp.enabled = true;
        dp_options.dp.noise_multiplier = 1.0;
        dp_options.dp.unit_is_file = false;
        dp_options.position_weight = 0;  // as train with DP-SGD
        Trainer dp_trainer(architecture, dp_options, features.narrow(0, 0, config.batch),
                           condition.narrow(0, 0, config.batch));
        dp_trainer.step();
        dp_trainer.step();
        for (int i = 0; i < repeats; ++i) {
            const double cpu_start = process_cpu_ms();
            auto start = std::chrono::steady_clock::now();
            dp_trainer.step();
            dp_ms.push_back(
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                    .count());
            dp_cpu_ms.push_back(process_cpu_ms() - cpu_start);
        }
        std::sort(dp_ms.begin(), dp_ms.end());
        std::sort(dp_cpu_ms.begin(), dp_cpu_ms.end());
    }
    std::sort(step_ms.begin(), step_ms.end());
    std::sort(step_cpu_ms.begin(), step_cpu_ms.end());
    const double median_ms = step_ms[step_ms.size() / 2];

    BenchReport report;
    report.preset = config.preset;
    report.params = model::parameter_count(architecture);
    report.threads = config.threads;
    report.batch = config.batch;
    report.frames = architecture.frames;
    report.feature_dim = architecture.feature_dim;
    report.ddim_steps = kDdimSteps;
    report.repeats = repeats;
    report.train_step_ms = median_ms;
    report.train_step_min_ms = step_ms.front();
    report.train_step_cpu_ms = step_cpu_ms[step_cpu_ms.size() / 2];
    report.clips_per_s = static_cast<double>(config.batch) * 1000.0 / median_ms;
    report.train_rss_growth_mb = rss_growth;
    if (config.dp) {
        report.dp = BenchReport::DpStep{
            dp_ms[dp_ms.size() / 2], dp_cpu_ms[dp_cpu_ms.size() / 2],
            dp_cpu_ms[dp_cpu_ms.size() / 2] / step_cpu_ms[step_cpu_ms.size() / 2]};
    }
    SB_RETURN_IF_ERROR(add_transfer_timings(report, architecture));
    report.peak_rss_mb = peak_rss_mb();
    return report;
}

double TransferBatchBenchReport::speedup() const {
    return bench.batched.transfers_per_s / bench.unbatched.transfers_per_s;
}

double TransferBatchBenchReport::cpu_speedup() const {
    return bench.batched.transfers_per_cpu_s / bench.unbatched.transfers_per_cpu_s;
}

double TransferBatchBenchReport::rows_per_call() const {
    return static_cast<double>(bench.stats.rows) /
           static_cast<double>(std::max<int64_t>(1, bench.stats.forward_calls));
}

// JSON keys: preset, params, threads, batch, frames, feature_dim, ddim_steps, train_step_ms,
// train_step_min_ms, train_step_cpu_ms, clips_per_s, train_rss_growth_mb, (with dp)
// dp_train_step_ms, dp_train_step_cpu_ms, dp_over_plain_cpu, encode_ms, decode_vanilla_ms,
// decode_kmcg_ms, peak_rss_mb.
void print(const BenchReport& report, bool json, std::ostream& out) {
    if (json) {
        json::Object o;
        o["preset"] = report.preset;
        o["params"] = report.params;
        o["threads"] = report.threads;
        o["batch"] = report.batch;
        o["frames"] = report.frames;
        o["feature_dim"] = report.feature_dim;
        o["ddim_steps"] = report.ddim_steps;
        o["train_step_ms"] = report.train_step_ms;
        o["train_step_min_ms"] = report.train_step_min_ms;
        // CPU time of the process (all threads): what the step costs when other work shares the
        // cores.
        o["train_step_cpu_ms"] = report.train_step_cpu_ms;
        o["clips_per_s"] = report.clips_per_s;
        o["train_rss_growth_mb"] = report.train_rss_growth_mb;
        if (report.dp) {
            o["dp_train_step_ms"] = report.dp->step_ms;
            o["dp_train_step_cpu_ms"] = report.dp->step_cpu_ms;
            o["dp_over_plain_cpu"] = report.dp->over_plain_cpu;
        }
        o["encode_ms"] = report.encode_ms;
        o["decode_vanilla_ms"] = report.decode_vanilla_ms;
        o["decode_kmcg_ms"] = report.decode_kmcg_ms;
        o["peak_rss_mb"] = report.peak_rss_mb;
        out << json::dump(o) << "\n";
        return;
    }
    out << format_text("preset %s: %lld parameters, %d thread(s), batch %lld x %lld frames\n",
                       report.preset.c_str(), static_cast<long long>(report.params), report.threads,
                       static_cast<long long>(report.batch), static_cast<long long>(report.frames));
    out << format_text(
        "  train step %.1f ms (median of %d; min %.1f), %.1f clips/s, peak RSS %.0f MB\n",
        report.train_step_ms, report.repeats, report.train_step_min_ms, report.clips_per_s,
        report.peak_rss_mb);
    if (report.dp) {
        out << format_text(
            "  DP-SGD step %.1f ms (median of %d; CPU %.1f ms vs %.1f ms plain: %.2fx)\n",
            report.dp->step_ms, report.repeats, report.dp->step_cpu_ms, report.train_step_cpu_ms,
            report.dp->over_plain_cpu);
    }
}

// JSON keys: preset, threads, frames, ddim_steps, method, concurrency, transfers, max_batch,
// queue_delay_ms, unbatched and batched ({wall_s, cpu_s, transfers_per_s, transfers_per_cpu_s,
// p50_ms, p95_ms}), speedup, cpu_speedup, batched_forward_calls, batched_model_cpu_s,
// batched_stack_cpu_s, batched_rows_per_call.
void print(const TransferBatchBenchReport& report, bool json, std::ostream& out) {
    const diffusion::ConcurrentTransferBench& bench = report.bench;
    if (json) {
        auto times = [](const diffusion::ConcurrentTransferTimes& t) {
            json::Object o;
            o["wall_s"] = t.wall_s;
            o["cpu_s"] = t.cpu_s;
            o["transfers_per_s"] = t.transfers_per_s;
            o["transfers_per_cpu_s"] = t.transfers_per_cpu_s;
            o["p50_ms"] = t.p50_ms;
            o["p95_ms"] = t.p95_ms;
            return o;
        };
        json::Object o;
        o["preset"] = report.preset;
        o["threads"] = report.threads;
        o["frames"] = report.frames;
        o["ddim_steps"] = report.ddim_steps;
        o["method"] = report.method;
        o["concurrency"] = bench.concurrency;
        o["transfers"] = bench.transfers;
        o["max_batch"] = report.max_batch;
        o["queue_delay_ms"] = report.queue_delay_ms;
        o["unbatched"] = times(bench.unbatched);
        o["batched"] = times(bench.batched);
        o["speedup"] = report.speedup();
        o["cpu_speedup"] = report.cpu_speedup();
        o["batched_forward_calls"] = bench.stats.forward_calls;
        o["batched_model_cpu_s"] = bench.stats.model_cpu_s;
        o["batched_stack_cpu_s"] = bench.stats.stack_cpu_s;
        o["batched_rows_per_call"] = report.rows_per_call();
        out << json::dump(o) << "\n";
        return;
    }
    out << format_text(
        "preset %s, %d frames, %s, %d steps: %d transfers at once, %d each, %d thread(s)\n",
        report.preset.c_str(), report.frames, report.method.c_str(), report.ddim_steps,
        bench.concurrency, report.rounds, report.threads);
    for (auto [name, t] : {std::pair{"unbatched", bench.unbatched}, {"batched", bench.batched}}) {
        out << format_text(
            "  %-9s %.2f transfers/s (%.2f per CPU second), p50 %.0f ms, p95 %.0f ms\n", name,
            t.transfers_per_s, t.transfers_per_cpu_s, t.p50_ms, t.p95_ms);
    }
    out << format_text(
        "  batched / unbatched: %.2fx wall, %.2fx CPU; %.1f windows per model call\n",
        report.speedup(), report.cpu_speedup(), report.rows_per_call());
    out << format_text(
        "  batched CPU: %.2f s of %.2f s in the batcher's model calls (%.2f s stacking "
        "rows), the rest on the transfers' own threads\n",
        bench.stats.model_cpu_s, bench.batched.cpu_s, bench.stats.stack_cpu_s);
}

int bench_command(const std::vector<std::string>& args) {
    BenchOptions config;
    bool json = false;
    cli::Command command(
        "site_trainer bench [--preset P] [--json] [--threads T] "
        "[--transfer-batch C [--transfer-rounds R] [--transfer-frames N] "
        "[--transfer-method M] [--transfer-delay MS]]",
        "Times one training step of a preset (batch 32 by default) on random "
        "data of its shape (a 22-joint skeleton: F = 137, C = 3), median of "
        "several steps after a warm-up; then a 50-step DDIM inversion, vanilla "
        "and KMCG decoding of one clip; and reports peak memory.");
    command.add_string("--preset", "P", "tiny | small | paper (default small)", &config.preset)
        .add_int("--threads", "T", "LibTorch threads (default 1)", &config.threads, 1, 64)
        .add_int("--batch", "B", "clips per training step (default 32)", &config.batch, int64_t{1},
                 int64_t{4096})
        .add_int("--repeats", "N", "timed steps (default 20 for tiny, 5 otherwise)",
                 &config.repeats, 0, 10000)
        .add_flag("--dp",
                  "also time a DP-SGD step (per-unit clipping and noise) beside the plain one",
                  &config.dp)
        .add_flag("--json", "print the timings as one JSON object", &json)
        .add_int("--transfer-batch", "C",
                 "instead: C concurrent transfers (50 steps) between two random models of the "
                 "preset, each alone on its thread, then step-batched; throughput and latency",
                 &config.transfer_batch, 1, 256)
        .add_int("--transfer-rounds", "R", "transfers per concurrent thread (default 2)",
                 &config.transfer_rounds, 1, 1000)
        .add_int("--transfer-frames", "N", "frames per motion (default: the preset's clip)",
                 &config.transfer_frames, 8, 9000)
        .add_string("--transfer-method", "M", "vanilla | projection | kmcg (default kmcg)",
                    &config.transfer_method)
        .add_double("--transfer-delay", "MS", "batch queue delay in ms (default 2)",
                    &config.transfer_delay_ms, 0.0, 1000.0);
    return cli::run(
        "site_trainer", command, args, [&]() { return config.validate(); },
        [&]() -> Status {
            if (config.transfer_batch > 0) {
                SB_ASSIGN_OR_RETURN(TransferBatchBenchReport report,
                                    run_transfer_batch_bench(config));
                print(report, json);
            } else {
                SB_ASSIGN_OR_RETURN(BenchReport report, run_bench(config));
                print(report, json);
            }
            return {};
        });
}

}  // namespace sb::site
