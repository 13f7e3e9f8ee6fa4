// site_trainer train: preprocesses a site's BVH files and trains its style model, with exact
// checkpoints; writes the model directory (manifest.json + weights.safetensors).
#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "common/model/model_dir.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "site_trainer/commands.h"
#include "site_trainer/trainer.h"

namespace sb::site {

namespace {

constexpr const char* kCheckpointFileName = "checkpoint.safetensors";

struct TrainConfig {
    std::string data_dir;
    std::string style;
    std::string out_dir;
    std::string preset = "small";
    int64_t steps = 2000;            // optimizer steps in total (a resumed run counts on)
    int64_t checkpoint_every = 500;  // steps between checkpoints; 0: only at the end / Ctrl-C
    int64_t stride = 8;              // frames between clip starts
    int threads = 1;                 // LibTorch intra-op threads
    bool resume = false;
    bool json = false;
    TrainerOptions trainer;

    Status validate() const {
        SB_RETURN_IF_ERROR(model::check_name(style, "--style"));
        SB_RETURN_IF_ERROR(model::preset_config(preset, 1, 1).status());
        return trainer.validate();
    }
};

Status write_model(const std::filesystem::path& out, const TrainConfig& config,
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
    return model::save_model_dir(out, manifest, trainer.ema_weights());
}

Status run_train(const TrainConfig& config) {
    at::set_num_threads(config.threads);
    const std::filesystem::path out(config.out_dir);
    const std::filesystem::path checkpoint = out / kCheckpointFileName;
    std::error_code ec;
    const bool has_checkpoint = std::filesystem::exists(checkpoint, ec);
    if (config.resume && !has_checkpoint) {
        return Status::not_found(checkpoint.string() +
                                 ": no checkpoint to resume (drop --resume to start a new run)");
    }
    if (!config.resume && (has_checkpoint || std::filesystem::exists(out / model::kManifestFileName, ec))) {
        return Status::already_exists(out.string() +
                                      " already holds a model or checkpoint: pass --resume to "
                                      "continue it, or choose another --out");
    }

    SB_ASSIGN_OR_RETURN(model::DenoiserConfig shape_only, model::preset_config(config.preset, 1, 1));
    spdlog::info("train: reading {} (clips of {} frames, stride {})", config.data_dir,
                 shape_only.frames, config.stride);
    SB_ASSIGN_OR_RETURN(TrainingSet set,
                        load_training_set(config.data_dir, shape_only.frames, config.stride));
    SB_ASSIGN_OR_RETURN(model::DenoiserConfig architecture,
                        model::preset_config(config.preset, set.layout.feature_dim(),
                                             set.layout.condition_dim()));
    spdlog::info("train: {} clips from {} files; F = {}, C = {}; preset {} ({} parameters)",
                 set.features.size(0), set.files, architecture.feature_dim,
                 architecture.condition_dim, config.preset, model::parameter_count(architecture));

    Trainer trainer(architecture, config.trainer, set.features, set.condition);
    SB_RETURN_IF_ERROR(util::ensure_directory(out));
    if (config.resume) {
        SB_RETURN_IF_ERROR(read_checkpoint(checkpoint, trainer));
        spdlog::info("train: resumed at step {} from {}", trainer.steps_done(), checkpoint.string());
    }

    util::install_stop_handlers();
    util::ProgressMeter progress("train", config.steps, "steps");
    bool stopped = false;
    while (trainer.steps_done() < config.steps) {
        if (util::stop_requested()) {
            stopped = true;
            break;
        }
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
                                 " of " + std::to_string(config.steps) + "; checkpoint written to " +
                                 checkpoint.string() + "; run the same command with --resume to continue");
    }
    SB_RETURN_IF_ERROR(write_model(out, config, trainer, set));

    json::Object summary;
    summary["model"] = out.string();
    summary["style"] = config.style;
    summary["preset"] = config.preset;
    summary["steps"] = trainer.steps_done();
    summary["clips"] = trainer.clip_count();
    summary["first_loss"] = trainer.first_loss();
    summary["final_loss"] = trainer.final_loss();
    summary["seconds"] = progress.elapsed_seconds();
    if (config.json) {
        std::printf("%s\n", json::dump(summary).c_str());
    } else {
        std::printf("trained style '%s' for %lld steps on %lld clips: loss %.4f -> %.4f; model in %s\n",
                    config.style.c_str(), static_cast<long long>(trainer.steps_done()),
                    static_cast<long long>(trainer.clip_count()), trainer.first_loss(),
                    trainer.final_loss(), out.string().c_str());
    }
    return {};
}

}  // namespace

int train_command(const std::vector<std::string>& args) {
    TrainConfig config;
    cli::Command command(
        "site_trainer train --data DIR --style NAME --out MODEL_DIR [options]",
        "Trains the style model of a directory of BVH files. Checkpoints atomically to "
        "MODEL_DIR/checkpoint.safetensors (every --checkpoint-every steps and on Ctrl-C); "
        "--resume continues exactly where it stopped. Writes MODEL_DIR/manifest.json and "
        "MODEL_DIR/weights.safetensors (EMA weights); no motion data is written there.");
    command.add_string("--data", "DIR", "directory of the site's .bvh files", &config.data_dir, true)
        .add_string("--style", "NAME", "style name: a-z, 0-9, '_', '-' (1..64)", &config.style, true)
        .add_string("--out", "MODEL_DIR", "model directory to write", &config.out_dir, true)
        .add_string("--preset", "P", "tiny | small | paper (default small)", &config.preset)
        .add_int("--steps", "N", "optimizer steps in total (default 2000)", &config.steps,
                 int64_t{1}, int64_t{1'000'000'000})
        .add_int("--batch", "B", "clips per step (default 32)", &config.trainer.batch,
                 int64_t{1}, int64_t{4096})
        .add_int("--seed", "S", "seed of every random choice (default 0)", &config.trainer.seed,
                 uint64_t{0}, uint64_t{1} << 53)
        .add_int("--threads", "T", "LibTorch threads (default 1: fastest on 2 cores)",
                 &config.threads, 1, 64)
        .add_flag("--resume", "continue from MODEL_DIR/checkpoint.safetensors", &config.resume)
        .add_int("--checkpoint-every", "N", "steps between checkpoints, 0 = only at the end (default 500)",
                 &config.checkpoint_every, int64_t{0}, int64_t{1'000'000'000})
        .add_int("--stride", "N", "frames between clip starts (default 8)", &config.stride,
                 int64_t{1}, int64_t{10'000})
        .add_double("--lr", "X", "AdamW learning rate (default 4e-4)", &config.trainer.lr, 1e-8, 1.0)
        .add_double("--cond-dropout", "P", "condition dropout probability (default 0.25)",
                    &config.trainer.cond_dropout, 0.0, 1.0)
        .add_flag("--json", "print the summary as JSON", &config.json);
    return cli::run(
        "site_trainer", command, args, [&] { return config.validate(); },
        [&] { return run_train(config); });
}

}  // namespace sb::site
