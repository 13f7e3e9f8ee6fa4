// site_trainer train: preprocesses a site's BVH files and trains its style model, with exact
// checkpoints; writes the model directory (manifest.json + weights.safetensors).
#include "site_trainer/train_command.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <set>

#include "common/model/model_dir.h"
#include "common/privacy/rdp.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "site_trainer/commands.h"
#include "site_trainer/text_format.h"
#include "site_trainer/trainer.h"

namespace sb::site {

namespace {

// Resolves the DP options once the number of units is known: the sample rate, the noise
// multiplier for --dp-epsilon, and the checks that refuse a run that cannot keep its budget.
Status resolve_dp(TrainOptions& config, const TrainingSet& set) {
    DpOptions& dp = config.trainer.dp;
    dp.enabled = true;
    dp.unit_is_file = config.dp_unit == "file";
    dp.clip_norm = config.dp_clip;
    dp.delta = config.dp_delta;
    dp.max_epsilon = config.dp_epsilon;
    dp.noise_draws = config.dp_noise_draws;
    dp.prior = statistics_phases(config.dp_stats);
    std::set<int64_t> files(set.clip_files.begin(), set.clip_files.end());
    const int64_t units =
        dp.unit_is_file ? static_cast<int64_t>(files.size()) : set.features.size(0);
    const double q =
        std::min(1.0, static_cast<double>(config.trainer.batch) / static_cast<double>(units));
    if (dp.delta >= 1.0 / static_cast<double>(units)) {
        return Status::invalid_argument(
            "--dp-delta " + std::to_string(dp.delta) + " is not below 1 / units = 1 / " +
            std::to_string(units) + " (" + config.dp_unit +
            "s): such a delta allows publishing a whole unit; choose a smaller --dp-delta");
    }
    // A resumed run continues its steps; the noise it derives must be the checkpoint's, so it
    // is derived from the same total --steps.
    if (config.dp_noise > 0) {
        dp.noise_multiplier = config.dp_noise;
        if (config.dp_epsilon > 0) {
            std::vector<privacy::AccountedPhase> phases = dp.prior;
            phases.push_back({q, dp.noise_multiplier, config.steps});
            const double planned = privacy::epsilon_for(phases, dp.delta);
            if (planned > config.dp_epsilon) {
                char reason[320];
                std::snprintf(reason, sizeof(reason),
                              "DP budget: %lld steps at noise %.4g and sample rate %.4g, with the "
                              "statistics, spend epsilon %.4g > --dp-epsilon %.4g (delta %.3g): "
                              "lower --steps or --batch, raise --dp-noise, or drop --dp-noise",
                              static_cast<long long>(config.steps), dp.noise_multiplier, q, planned,
                              config.dp_epsilon, dp.delta);
                return Status::invalid_argument(reason);
            }
        }
    } else {
        auto sigma = privacy::noise_multiplier_for(config.dp_epsilon, dp.delta, q, config.steps,
                                                   /*max_noise_multiplier=*/1000.0, dp.prior);
        if (!sigma.ok()) return sigma.status().with_prefix("DP budget");
        dp.noise_multiplier = *sigma;
    }
    std::vector<privacy::AccountedPhase> phases = dp.prior;
    phases.push_back({q, dp.noise_multiplier, config.steps});
    spdlog::info(
        "train: DP-SGD per {} ({} units, sample rate {:.4g}), clip {:.4g}, noise "
        "multiplier {:.4g}, K = {}; statistics: noise {:.4g} ({} / {} units clipped); {} steps "
        "and the statistics spend epsilon {:.4g} at delta {:.3g} (the steps alone {:.4g})",
        config.dp_unit, units, q, dp.clip_norm, dp.noise_multiplier, dp.noise_draws,
        config.dp_stats.noise_multiplier, set.dp_statistics ? set.dp_statistics->mean_clipped : 0,
        set.dp_statistics ? set.dp_statistics->spread_clipped : 0, config.steps,
        privacy::epsilon_for(phases, dp.delta), dp.delta,
        privacy::epsilon_for(q, dp.noise_multiplier, config.steps, dp.delta));
    return {};
}

Status write_model(const std::filesystem::path& out, const TrainOptions& config,
                   const Trainer& trainer, const TrainingSet& set) {
    model::Manifest manifest;
    manifest.style = config.style;
    manifest.architecture = trainer.config();
    manifest.layout = set.layout;
    manifest.standardization = set.standardization;
    manifest.training.preset = config.preset;
    manifest.training.steps = trainer.steps_done();
    manifest.training.batch = trainer.options().batch;
    manifest.training.seed = static_cast<int64_t>(trainer.options().seed);
    manifest.training.clips = trainer.clip_count();
    manifest.training.first_loss = trainer.first_loss();
    manifest.training.final_loss = trainer.final_loss();
    if (trainer.options().dp.enabled) {
        // The losses are statistics of the private data without noise: a DP bundle withholds them.
        manifest.training.first_loss = 0;
        manifest.training.final_loss = 0;
        const DpOptions& dp = trainer.options().dp;
        model::PrivacyRecord record;
        record.unit = dp.unit_is_file ? "file" : "clip";
        record.sample_rate = trainer.sample_rate();
        record.noise_multiplier = dp.noise_multiplier;
        record.clip_norm = dp.clip_norm;
        record.steps = trainer.steps_done();
        record.noise_draws = dp.noise_draws;
        record.epsilon = trainer.privacy_spent().epsilon;
        record.delta = dp.delta;
        model::StatisticsPrivacyRecord statistics;
        statistics.noise_multiplier = config.dp_stats.noise_multiplier;
        statistics.releases = statistics_phases(config.dp_stats).front().steps;
        statistics.mean_clip = config.dp_stats.mean_clip;
        statistics.spread_clip = config.dp_stats.spread_clip;
        record.statistics = statistics;
        manifest.privacy = record;
    }
    return model::save_model_dir(out, manifest, trainer.ema_weights());
}

}  // namespace

TrainerOptions train_defaults() {
    TrainerOptions options;
    options.position_weight = 1.0;
    return options;
}

Status TrainOptions::validate() const {
    SB_RETURN_IF_ERROR(model::check_name(style, "--style"));
    SB_RETURN_IF_ERROR(model::parse_adapter_kind(adapter).status().with_prefix("--adapter"));
    if (base_dir.empty() && (adapter != "film" || dp_unit_clips != TrainOptions{}.dp_unit_clips)) {
        return Status::invalid_argument("--adapter and --dp-unit-clips need --base");
    }
    if (!base_dir.empty() && steps < 0) return Status::invalid_argument("--steps must be >= 0");
    if (!statistics_from.empty() && (dp_requested || !base_dir.empty())) {
        return Status::invalid_argument(
            "--statistics-from trains a model of its own without DP (an adapter always uses its "
            "base's statistics; DP releases its own)");
    }
    SB_RETURN_IF_ERROR(model::preset_config(preset, 1, 1).status());
    if (dp_requested) {
        if (dp_unit != "file" && dp_unit != "clip") {
            return Status::invalid_argument("--dp-unit must be file or clip, got '" + dp_unit +
                                            "'");
        }
        if (dp_epsilon <= 0 && dp_noise <= 0) {
            return Status::invalid_argument(
                "DP-SGD needs --dp-epsilon E (the noise is derived) or --dp-noise SIGMA");
        }
        SB_RETURN_IF_ERROR(dp_stats.validate());
    }
    TrainerOptions checked = trainer;
    checked.dp.enabled = dp_requested;  // resolve_dp turns it on after the data are read
    checked.dp.noise_multiplier = 1;    // resolved then too
    // An adapter's per-row gradients cover the position loss under DP (adapter_trainer.h).
    if (!base_dir.empty()) checked.position_weight = 0;
    return checked.validate();
}

Result<TrainReport> run_train(const TrainOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    if (!options.base_dir.empty()) return run_train_adapter(options);
    TrainOptions config = options;  // resolve_dp fills in the DP options
    at::set_num_threads(config.threads);
    const std::filesystem::path out(config.out_dir);
    SB_ASSIGN_OR_RETURN(const std::filesystem::path checkpoint,
                        checkpoint_for_run(out, config.resume));

    SB_ASSIGN_OR_RETURN(model::DenoiserConfig shape_only,
                        model::preset_config(config.preset, 1, 1));
    spdlog::info("train: reading {} (clips of {} frames, stride {}{})", config.data_dir,
                 shape_only.frames, config.stride, config.mirror ? ", with mirror images" : "");
    std::optional<DpStatisticsRequest> dp_statistics;
    if (config.dp_requested) {
        // The statistics' noise comes from a secret seed kept beside the checkpoint.
        SB_ASSIGN_OR_RETURN(uint64_t noise_seed, load_or_create_noise_seed(out));
        dp_statistics = DpStatisticsRequest{config.dp_stats, config.dp_unit == "file", noise_seed};
        config.trainer.dp.noise_seed = noise_seed;  // and DP-SGD's noise
    }
    TrainingSet set;
    if (!config.statistics_from.empty()) {
        auto source = model::load_model_dir(config.statistics_from);
        if (!source.ok()) return source.status().with_prefix("--statistics-from");
        SB_ASSIGN_OR_RETURN(set, load_training_set_for_base(
                                     config.data_dir, source->layout, source->standardization,
                                     shape_only.frames, config.stride, config.mirror));
    } else {
        SB_ASSIGN_OR_RETURN(
            set, load_training_set(config.data_dir, shape_only.frames, config.stride,
                                   dp_statistics ? &*dp_statistics : nullptr, config.mirror));
    }
    SB_ASSIGN_OR_RETURN(
        model::DenoiserConfig architecture,
        model::preset_config(config.preset, set.layout.feature_dim(), set.layout.condition_dim()));
    spdlog::info("train: {} clips from {} files; F = {}, C = {}; preset {} ({} parameters)",
                 set.features.size(0), set.files, architecture.feature_dim,
                 architecture.condition_dim, config.preset, model::parameter_count(architecture));

    if (config.dp_requested) SB_RETURN_IF_ERROR(resolve_dp(config, set));
    std::optional<BodyPositions> positions;
    if (config.trainer.position_weight > 0) {
        SB_ASSIGN_OR_RETURN(positions, BodyPositions::make(set.layout, set.standardization));
    }
    Trainer trainer(architecture, config.trainer, set.features, set.condition, set.clip_files,
                    std::move(positions));
    SB_RETURN_IF_ERROR(util::ensure_directory(out));
    if (config.resume) {
        SB_RETURN_IF_ERROR(read_checkpoint(checkpoint, trainer));
        spdlog::info("train: resumed at step {} from {}", trainer.steps_done(),
                     checkpoint.string());
    }

    util::install_stop_handlers();
    util::ProgressMeter progress("train", config.steps, "steps");
    bool stopped = false;
    std::optional<std::string> budget_reason;
    while (trainer.steps_done() < config.steps) {
        if (util::stop_requested()) {
            stopped = true;
            break;
        }
        if ((budget_reason = trainer.budget_exhausted())) break;
        StepLoss loss = trainer.step();
        if (!std::isfinite(loss.total)) {
            return Status::internal("loss is not finite at step " +
                                    std::to_string(trainer.steps_done()) +
                                    " (try a lower --lr; the last checkpoint is kept)");
        }
        char detail[64];
        std::snprintf(detail, sizeof(detail), "loss %.4f", loss.total);
        progress.update(trainer.steps_done(), detail,
                        trainer.steps_done() * trainer.options().batch, "clips");
        if (config.checkpoint_every > 0 && trainer.steps_done() % config.checkpoint_every == 0 &&
            trainer.steps_done() < config.steps) {
            SB_RETURN_IF_ERROR(write_checkpoint(checkpoint, trainer));
            spdlog::debug("train: checkpoint at step {}", trainer.steps_done());
        }
    }
    SB_RETURN_IF_ERROR(write_checkpoint(checkpoint, trainer));
    if (stopped) {
        return Status::cancelled("interrupted at step " + std::to_string(trainer.steps_done()) +
                                 " of " + std::to_string(config.steps) +
                                 "; checkpoint written to " + checkpoint.string() +
                                 "; run the same command with --resume to continue");
    }
    SB_RETURN_IF_ERROR(write_model(out, config, trainer, set));
    if (budget_reason) {
        return Status::cancelled("DP budget: " + *budget_reason + "; the model of step " +
                                 std::to_string(trainer.steps_done()) + " is written to " +
                                 out.string() + " with that epsilon");
    }

    TrainReport report;
    report.model = out.string();
    report.style = config.style;
    report.preset = config.preset;
    report.steps = trainer.steps_done();
    report.clips = trainer.clip_count();
    report.first_loss = trainer.first_loss();
    report.final_loss = trainer.final_loss();
    report.seconds = progress.elapsed_seconds();
    report.parameters = model::parameter_count(architecture);
    if (trainer.options().dp.enabled) {
        const DpOptions& dp = trainer.options().dp;
        report.privacy =
            TrainPrivacy{config.dp_unit,      trainer.privacy_spent().epsilon, dp.delta,
                         dp.noise_multiplier, trainer.sample_rate(),           dp.clip_norm};
    }
    return report;
}

void print(const TrainReport& report, bool json, std::ostream& out) {
    if (json) {
        json::Object summary;
        summary["model"] = report.model;
        summary["style"] = report.style;
        summary["preset"] = report.preset;
        summary["steps"] = report.steps;
        summary["clips"] = report.clips;
        summary["first_loss"] = report.first_loss;
        summary["final_loss"] = report.final_loss;
        summary["seconds"] = report.seconds;
        summary["parameters"] = report.parameters;
        if (!report.base.empty()) {
            summary["base"] = report.base;
            summary["init_style"] = report.init_style;
        }
        if (report.privacy) {
            summary["dp_epsilon"] = report.privacy->epsilon;
            summary["dp_delta"] = report.privacy->delta;
            summary["dp_noise_multiplier"] = report.privacy->noise_multiplier;
            summary["dp_sample_rate"] = report.privacy->sample_rate;
        }
        out << json::dump(summary) << "\n";
        return;
    }
    out << format_text(
        "trained style '%s' for %lld steps on %lld clips: loss %.4f -> %.4f; model in %s\n",
        report.style.c_str(), static_cast<long long>(report.steps),
        static_cast<long long>(report.clips), report.first_loss, report.final_loss,
        report.model.c_str());
    if (report.privacy) {
        const TrainPrivacy& dp = *report.privacy;
        out << format_text(
            "DP-SGD per %s: (epsilon %.4g, delta %.3g) after %lld steps (noise %.4g, sample rate "
            "%.4g, clip %.4g)\n",
            dp.unit.c_str(), dp.epsilon, dp.delta, static_cast<long long>(report.steps),
            dp.noise_multiplier, dp.sample_rate, dp.clip_norm);
    }
}

cli::Command train_command_line(TrainOptions& config, bool& json) {
    cli::Command command(
        "site_trainer train --data DIR --style NAME --out MODEL_DIR [options]",
        "Trains the style model of a directory of BVH files. Checkpoints atomically to "
        "MODEL_DIR/checkpoint.safetensors (every --checkpoint-every steps and on Ctrl-C); "
        "--resume continues exactly where it stopped. Writes MODEL_DIR/manifest.json and "
        "MODEL_DIR/weights.safetensors (EMA weights); no motion data is written there.");
    command
        .add_string("--data", "DIR", "directory of the site's .bvh files", &config.data_dir, true)
        .add_string("--style", "NAME", "style name: a-z, 0-9, '_', '-' (1..64)", &config.style,
                    true)
        .add_string("--out", "MODEL_DIR", "model directory to write", &config.out_dir, true)
        .add_string("--preset", "P", "tiny | small | paper (default small)", &config.preset)
        .add_int("--steps", "N",
                 "optimizer steps in total (default 2000; with --base 600, with --base and DP "
                 "100, and 0 keeps the starting public style)",
                 &config.steps, int64_t{0}, int64_t{1'000'000'000})
        .add_int("--batch", "B",
                 "clips per step (default 32; with --base and DP 64 files, each sampled with "
                 "probability min(1, 64 / files))",
                 &config.trainer.batch, int64_t{1}, int64_t{4096})
        .add_int("--seed", "S", "seed of every random choice (default 0)", &config.trainer.seed,
                 uint64_t{0}, uint64_t{1} << 53)
        .add_int("--threads", "T", "LibTorch threads (default 1: fastest on 2 cores)",
                 &config.threads, 1, 64)
        .add_flag("--resume", "continue from MODEL_DIR/checkpoint.safetensors", &config.resume)
        .add_int("--checkpoint-every", "N",
                 "steps between checkpoints, 0 = only at the end (default 500)",
                 &config.checkpoint_every, int64_t{0}, int64_t{1'000'000'000})
        .add_int("--stride", "N", "frames between clip starts (default 8)", &config.stride,
                 int64_t{1}, int64_t{10'000})
        .add_flag("--mirror",
                  "also train on each file's left-right mirror image (a symmetric rig with "
                  "Left/Right or _L/_R joint names; the image is in its file's privacy unit)",
                  &config.mirror)
        .add_double("--lr", "X",
                    "AdamW learning rate (default 4e-4; with --base 2e-3, with --base and DP 5e-3)",
                    &config.trainer.lr, 1e-8, 1.0)
        .add_string("--base", "BASE_DIR",
                    "train an adapter of this base model (site_trainer pretrain) instead of a "
                    "model of its own: only the adapter trains, the data are standardized with "
                    "the base's statistics",
                    &config.base_dir)
        .add_string("--statistics-from", "MODEL_DIR",
                    "standardize with this model's statistics and layout (a base's: public data) "
                    "instead of the data's, so none of the data's statistics is published",
                    &config.statistics_from)
        .add_string("--adapter", "KIND",
                    "with --base: embedding (the style vector), film (and every layer's FiLM "
                    "offsets; default) or lowrank (and rank-4 updates of every feed-forward "
                    "output and of the output projection)",
                    &config.adapter)
        .add_int("--dp-unit-clips", "N",
                 "with --base and DP: clips a sampled file contributes per step, each with its "
                 "mirror image under --mirror (default 1)",
                 &config.dp_unit_clips, int64_t{1}, int64_t{64})
        .add_double("--dp-choice-noise", "SIGMA",
                    "with --base and DP: noise multiplier of the vote that picks the starting "
                    "public style (default 4; its cost is in epsilon)",
                    &config.dp_choice_noise, 1e-3, 1e4)
        .add_double("--cond-dropout", "P", "condition dropout probability (default 0.25)",
                    &config.trainer.cond_dropout, 0.0, 1.0)
        .add_double("--position-weight", "W",
                    "weight of a loss on the predicted body-frame joint positions and their "
                    "frame-to-frame motion, by forward kinematics, 0 = off (default 1; 0 with "
                    "DP-SGD, which does not offer it)",
                    &config.trainer.position_weight, 0.0, 100.0)
        .add_double("--dp-epsilon", "E",
                    "DP-SGD: the (epsilon, delta) budget; without --dp-noise the noise is derived "
                    "to spend it over --steps",
                    &config.dp_epsilon, 1e-3, 1e4)
        .add_double("--dp-delta", "D", "DP-SGD: delta (default 1e-5; below 1 / units)",
                    &config.dp_delta, 1e-15, 0.5)
        .add_double("--dp-noise", "SIGMA", "DP-SGD: noise multiplier (noise std / clip norm)",
                    &config.dp_noise, 1e-3, 1e4)
        .add_double("--dp-clip", "C",
                    "DP-SGD: per-unit gradient L2 bound (default 1; with --base and DP 0.1)",
                    &config.dp_clip, 1e-6, 1e6)
        .add_string("--dp-unit", "U",
                    "DP-SGD privacy unit: file (a recording session: one patient visit; default) "
                    "or clip",
                    &config.dp_unit)
        .add_int("--dp-noise-draws", "K",
                 "DP-SGD: diffusion times per unit, averaged before clipping (default 1; with "
                 "--base and DP 2)",
                 &config.dp_noise_draws, int64_t{1}, int64_t{64})
        .add_double("--dp-stats-noise", "SIGMA",
                    "DP: noise multiplier of the standardization statistics' two releases "
                    "(default 4; their cost is in epsilon)",
                    &config.dp_stats.noise_multiplier, 1e-3, 1e4)
        .add_flag("--json", "print the summary as JSON", &json);
    return command;
}

void resolve_train_defaults(const cli::Command& command, TrainOptions& config) {
    config.dp_requested = config.dp_epsilon > 0 || config.dp_noise > 0 ||
                          command.given("--dp-clip") || command.given("--dp-unit") ||
                          command.given("--dp-delta") || command.given("--dp-noise-draws") ||
                          command.given("--dp-stats-noise");
    const bool adapter = !config.base_dir.empty();
    config.lr_given = command.given("--lr");
    if (!adapter) {
        // DP-SGD of a model of its own has no per-unit gradients of the position loss; an
        // adapter's per-row gradients cover it.
        if (config.dp_requested && !command.given("--position-weight")) {
            config.trainer.position_weight = 0;
        }
        return;
    }
    if (!command.given("--steps")) config.steps = config.dp_requested ? 100 : 600;
    if (!config.lr_given) {
        config.trainer.lr = config.dp_requested ? kAdapterDpDefaultLr : kAdapterDefaultLr;
        config.lr_given = true;
    }
    // An adapter's DP settings, chosen on a public style standing in for a clinic
    // (docs/adapters.md): its unit gradients are about 0.05-0.1 long, so clip 0.1 keeps most of
    // their signal; fewer, larger steps spend the budget better.
    if (config.dp_requested) {
        if (!command.given("--dp-clip")) config.dp_clip = 0.1;
        if (!command.given("--batch")) config.trainer.batch = 64;
        if (!command.given("--dp-noise-draws")) config.dp_noise_draws = 2;
    }
}

int train_command(const std::vector<std::string>& args) {
    TrainOptions config;
    bool json = false;
    cli::Command command = train_command_line(config, json);
    return cli::run(
        "site_trainer", command, args,
        [&] {
            resolve_train_defaults(command, config);
            if (config.base_dir.empty() && config.steps < 1) {
                return Status::invalid_argument("--steps must be >= 1 (0 only with --base)");
            }
            return config.validate();
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(TrainReport report, run_train(config));
            print(report, json);
            return {};
        });
}

}  // namespace sb::site
