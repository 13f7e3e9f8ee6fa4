// site_trainer pretrain: trains a base model (one denoiser conditioned on a learned style
// embedding) on public motion capture of several styles.
#include "site_trainer/pretrain_command.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "common/model/model_dir.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "site_trainer/text_format.h"

namespace sb::site {

namespace {

Result<std::vector<std::string>> style_directories(const PretrainOptions& options) {
    if (!options.styles.empty()) return options.styles;
    std::vector<std::string> styles;
    std::error_code ec;
    const std::filesystem::path root(options.data_root);
    if (!std::filesystem::is_directory(root, ec)) {
        return Status::not_found(options.data_root +
                                 ": no such directory (expected ROOT/<style>/*.bvh)");
    }
    for (std::filesystem::directory_iterator it(root, ec), end; !ec && it != end;
         it.increment(ec)) {
        if (it->is_directory(ec)) styles.push_back(it->path().filename().string());
    }
    if (ec) return Status::io_error(options.data_root + ": cannot list: " + ec.message());
    std::sort(styles.begin(), styles.end());
    if (styles.size() < 2) {
        return Status::invalid_argument(options.data_root + " holds " +
                                        std::to_string(styles.size()) +
                                        " style directories; a base needs at least 2");
    }
    return styles;
}

}  // namespace

TrainerOptions pretrain_defaults() {
    TrainerOptions options;
    options.position_weight = 1.0;
    return options;
}

Status PretrainOptions::validate() const {
    SB_RETURN_IF_ERROR(model::check_name(name, "--name"));
    SB_RETURN_IF_ERROR(model::preset_config(preset, 1, 1).status());
    std::set<std::string> seen;
    for (const std::string& style : styles) {
        SB_RETURN_IF_ERROR(model::check_name(style, "--styles entry"));
        if (!seen.insert(style).second) {
            return Status::invalid_argument("--styles names '" + style + "' twice");
        }
    }
    if (trainer.dp.enabled) {
        return Status::invalid_argument("a base is trained on public data: no DP options");
    }
    if (scale != "pooled" && scale != "within-style") {
        return Status::invalid_argument("--scale must be pooled or within-style, got '" + scale +
                                        "'");
    }
    return trainer.validate();
}

Result<PretrainReport> run_pretrain(const PretrainOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    at::set_num_threads(options.threads);
    const std::filesystem::path out(options.out_dir);
    SB_ASSIGN_OR_RETURN(const std::filesystem::path checkpoint,
                        checkpoint_for_run(out, options.resume));
    SB_ASSIGN_OR_RETURN(std::vector<std::string> styles, style_directories(options));
    if (static_cast<int64_t>(styles.size()) > model::DenoiserConfigLimits::kMaxStyles) {
        return Status::invalid_argument("a base holds at most " +
                                        std::to_string(model::DenoiserConfigLimits::kMaxStyles) +
                                        " styles, ROOT has " + std::to_string(styles.size()));
    }
    SB_ASSIGN_OR_RETURN(model::DenoiserConfig shape_only,
                        model::preset_config(options.preset, 1, 1));

    // Every style on one layout: the first style's first file's.
    motion::Dataset all;
    std::vector<int64_t> clip_styles;
    PretrainReport report;
    motion::ClipOptions clip_options;
    clip_options.frames = static_cast<int>(shape_only.frames);
    clip_options.stride = static_cast<int>(options.stride);
    clip_options.mirror = options.mirror;
    for (size_t s = 0; s < styles.size(); ++s) {
        SB_RETURN_IF_ERROR(model::check_name(styles[s], "style directory"));
        const std::filesystem::path dir = std::filesystem::path(options.data_root) / styles[s];
        auto dataset = motion::load_clips(dir, clip_options);
        if (!dataset.ok()) return dataset.status().with_prefix("style '" + styles[s] + "'");
        if (s == 0) {
            all.layout = dataset->layout;
            clip_options.layout = dataset->layout;
            clip_options.features.contact_joints = dataset->layout.contact_joints;
        }
        spdlog::info("pretrain: style '{}': {} clips from {} files", styles[s],
                     dataset->clips.size(), dataset->files.size());
        report.style_clips.push_back(static_cast<int64_t>(dataset->clips.size()));
        for (motion::Clip& clip : dataset->clips) {
            clip.file = styles[s] + "/" + clip.file;  // file names are per style directory
            all.clips.push_back(std::move(clip));
            clip_styles.push_back(static_cast<int64_t>(s) + 1);
        }
        for (motion::FileReport& file : dataset->files) all.files.push_back(std::move(file));
    }
    TrainingSet set;
    if (options.scale == "within-style") {
        SB_ASSIGN_OR_RETURN(motion::Standardization pooled,
                            motion::compute_standardization(all.clips, all.layout));
        // Each style's variance about its own mean, averaged with equal weights.
        std::vector<double> feature_var(pooled.feature_std.size(), 0.0);
        std::vector<double> condition_var(pooled.condition_std.size(), 0.0);
        size_t begin = 0;
        for (size_t s = 0; s < styles.size(); ++s) {
            const size_t end = begin + static_cast<size_t>(report.style_clips[s]);
            std::vector<motion::Clip> own(all.clips.begin() + static_cast<std::ptrdiff_t>(begin),
                                          all.clips.begin() + static_cast<std::ptrdiff_t>(end));
            SB_ASSIGN_OR_RETURN(motion::Standardization one,
                                motion::compute_standardization(own, all.layout, /*min_std=*/1e-9));
            for (size_t i = 0; i < feature_var.size(); ++i)
                feature_var[i] += static_cast<double>(one.feature_std[i]) * one.feature_std[i];
            for (size_t i = 0; i < condition_var.size(); ++i)
                condition_var[i] +=
                    static_cast<double>(one.condition_std[i]) * one.condition_std[i];
            begin = end;
        }
        const double count = static_cast<double>(styles.size());
        for (size_t i = 0; i < feature_var.size(); ++i) {
            pooled.feature_std[i] = static_cast<float>(
                std::max(motion::kDefaultMinStd, std::sqrt(feature_var[i] / count)));
        }
        for (size_t i = 0; i < condition_var.size(); ++i) {
            pooled.condition_std[i] = static_cast<float>(
                std::max(motion::kDefaultMinStd, std::sqrt(condition_var[i] / count)));
        }
        SB_ASSIGN_OR_RETURN(set, make_training_set(all, pooled));
    } else {
        SB_ASSIGN_OR_RETURN(set, make_training_set(all));
    }
    SB_ASSIGN_OR_RETURN(
        model::DenoiserConfig architecture,
        model::preset_config(options.preset, set.layout.feature_dim(), set.layout.condition_dim()));
    architecture.styles = static_cast<int64_t>(styles.size());
    if (options.dropout >= 0) architecture.dropout = options.dropout;
    SB_RETURN_IF_ERROR(architecture.validate());
    spdlog::info("pretrain: {} clips of {} styles; preset {} ({} parameters)", set.features.size(0),
                 styles.size(), options.preset, model::parameter_count(architecture));
    std::optional<BodyPositions> positions;
    if (options.trainer.position_weight > 0) {
        SB_ASSIGN_OR_RETURN(positions, BodyPositions::make(set.layout, set.standardization));
    }
    TrainerOptions trainer_options = options.trainer;
    if (options.lr_decay) trainer_options.lr_decay_steps = options.steps;
    Trainer trainer(architecture, trainer_options, set.features, set.condition, set.clip_files,
                    std::move(positions), clip_styles);
    SB_RETURN_IF_ERROR(util::ensure_directory(out));
    if (options.resume) {
        SB_RETURN_IF_ERROR(read_checkpoint(checkpoint, trainer));
        spdlog::info("pretrain: resumed at step {}", trainer.steps_done());
    }
    util::install_stop_handlers();
    util::ProgressMeter progress("pretrain", options.steps, "steps");
    bool stopped = false;
    while (trainer.steps_done() < options.steps) {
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
        progress.update(trainer.steps_done(), format_text("loss %.4f", loss.total),
                        trainer.steps_done() * trainer.options().batch, "clips");
        if (options.checkpoint_every > 0 && trainer.steps_done() % options.checkpoint_every == 0 &&
            trainer.steps_done() < options.steps) {
            SB_RETURN_IF_ERROR(write_checkpoint(checkpoint, trainer));
        }
    }
    SB_RETURN_IF_ERROR(write_checkpoint(checkpoint, trainer));
    if (stopped) {
        return Status::cancelled("interrupted at step " + std::to_string(trainer.steps_done()) +
                                 " of " + std::to_string(options.steps) +
                                 "; checkpoint written to " + checkpoint.string() +
                                 "; run the same command with --resume to continue");
    }
    model::Manifest manifest;
    manifest.format_version = model::kManifestFormatVersionBaseAdapter;
    manifest.kind = model::ModelKind::kBase;
    manifest.style = options.name;
    manifest.base_styles = styles;
    manifest.architecture = architecture;
    manifest.layout = set.layout;
    manifest.standardization = set.standardization;
    manifest.training.preset = options.preset;
    manifest.training.steps = trainer.steps_done();
    manifest.training.batch = trainer.options().batch;
    manifest.training.seed = static_cast<int64_t>(trainer.options().seed);
    manifest.training.clips = trainer.clip_count();
    manifest.training.first_loss = trainer.first_loss();
    manifest.training.final_loss = trainer.final_loss();
    SB_RETURN_IF_ERROR(model::save_model_dir(out, manifest, trainer.ema_weights()));

    report.model = out.string();
    report.name = options.name;
    report.styles = styles;
    report.steps = trainer.steps_done();
    report.clips = trainer.clip_count();
    report.parameters = model::parameter_count(architecture);
    report.first_loss = trainer.first_loss();
    report.final_loss = trainer.final_loss();
    report.seconds = progress.elapsed_seconds();
    return report;
}

void print(const PretrainReport& report, bool json, std::ostream& out) {
    if (json) {
        json::Object o;
        o["model"] = report.model;
        o["name"] = report.name;
        json::Array styles;
        for (size_t i = 0; i < report.styles.size(); ++i) {
            json::Object s;
            s["style"] = report.styles[i];
            s["clips"] = report.style_clips[i];
            styles.emplace_back(s);
        }
        o["styles"] = styles;
        o["steps"] = report.steps;
        o["clips"] = report.clips;
        o["parameters"] = report.parameters;
        o["first_loss"] = report.first_loss;
        o["final_loss"] = report.final_loss;
        o["seconds"] = report.seconds;
        out << json::dump(o) << "\n";
        return;
    }
    out << format_text(
        "trained base '%s' (%zu styles, %lld parameters) for %lld steps on %lld "
        "clips: loss %.4f -> %.4f; base in %s\n",
        report.name.c_str(), report.styles.size(), static_cast<long long>(report.parameters),
        static_cast<long long>(report.steps), static_cast<long long>(report.clips),
        report.first_loss, report.final_loss, report.model.c_str());
}

PretrainArgs::PretrainArgs() { options.trainer = pretrain_defaults(); }

void PretrainArgs::finish() {
    options.mirror = !no_mirror;
    options.styles.clear();
    size_t begin = 0;
    while (!styles.empty() && begin <= styles.size()) {
        size_t end = styles.find(',', begin);
        if (end == std::string::npos) end = styles.size();
        if (end > begin) options.styles.push_back(styles.substr(begin, end - begin));
        begin = end + 1;
    }
}

cli::Command pretrain_command_line(PretrainArgs& words) {
    PretrainOptions& config = words.options;
    std::string& styles = words.styles;
    cli::Command command(
        "site_trainer pretrain --data ROOT --out BASE_DIR [options]",
        "Trains a base model on public motion capture of several styles (ROOT/<style>/*.bvh, one "
        "skeleton): one denoiser conditioned on a learned embedding per style, with a null style "
        "(style dropout), standardized with these data's statistics. Sites train adapters of it "
        "with `site_trainer train --base BASE_DIR`. Checkpoints and --resume as train.");
    command
        .add_string("--data", "ROOT", "one directory of .bvh files per public style",
                    &config.data_root, true)
        .add_string("--out", "BASE_DIR", "model directory to write", &config.out_dir, true)
        .add_string("--name", "NAME", "the base's name (default base)", &config.name)
        .add_string("--styles", "A,B,...", "style directories of ROOT to use (default: all)",
                    &styles)
        .add_string("--preset", "P", "tiny | small | paper (default tiny)", &config.preset)
        .add_int("--steps", "N", "optimizer steps in total (default 20000)", &config.steps,
                 int64_t{1}, int64_t{1'000'000'000})
        .add_int("--batch", "B", "clips per step (default 32)", &config.trainer.batch, int64_t{1},
                 int64_t{4096})
        .add_int("--seed", "S", "seed of every random choice (default 0)", &config.trainer.seed,
                 uint64_t{0}, uint64_t{1} << 53)
        .add_int("--threads", "T", "LibTorch threads (default 1)", &config.threads, 1, 64)
        .add_flag("--resume", "continue from BASE_DIR/checkpoint.safetensors", &config.resume)
        .add_int("--checkpoint-every", "N", "steps between checkpoints (default 1000)",
                 &config.checkpoint_every, int64_t{0}, int64_t{1'000'000'000})
        .add_int("--stride", "N", "frames between clip starts (default 8)", &config.stride,
                 int64_t{1}, int64_t{10'000})
        .add_flag("--no-mirror", "do not also train on each file's left-right mirror image",
                  &words.no_mirror)
        .add_string("--scale", "S",
                    "the standardization's spread: pooled (all clips together) or within-style "
                    "(about each style's own mean, averaged over styles; default pooled)",
                    &config.scale)
        .add_flag("--lr-decay",
                  "let the learning rate fall along a half cosine to a tenth over --steps",
                  &config.lr_decay)
        .add_double("--lr", "X", "AdamW learning rate (default 4e-4)", &config.trainer.lr, 1e-8,
                    1.0)
        .add_double("--dropout", "P",
                    "dropout of the denoiser's attention and feed-forward outputs while it "
                    "trains (default: the preset's, 0.1)",
                    &config.dropout, 0.0, 0.9)
        .add_double("--cond-dropout", "P", "condition dropout probability (default 0.25)",
                    &config.trainer.cond_dropout, 0.0, 1.0)
        .add_double("--style-dropout", "P", "style dropout probability (default 0.1)",
                    &config.trainer.style_dropout, 0.0, 1.0)
        .add_double("--position-weight", "W",
                    "weight of the body-frame joint position loss, 0 = off (default 1)",
                    &config.trainer.position_weight, 0.0, 100.0)
        .add_flag("--json", "print the summary as JSON", &words.json);
    return command;
}

int pretrain_command(const std::vector<std::string>& args) {
    PretrainArgs words;
    cli::Command command = pretrain_command_line(words);
    return cli::run(
        "site_trainer", command, args,
        [&] {
            words.finish();
            return words.options.validate();
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(PretrainReport report, run_pretrain(words.options));
            print(report, words.json);
            return {};
        });
}

}  // namespace sb::site
