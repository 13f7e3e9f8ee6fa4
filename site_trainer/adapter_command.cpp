// site_trainer train --base: a site's adapter of a public base model (adapter_trainer.h).
#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "common/model/model_dir.h"
#include "common/privacy/rdp.h"
#include "common/util/fs.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "site_trainer/adapter_trainer.h"
#include "site_trainer/text_format.h"
#include "site_trainer/train_command.h"

namespace sb::site {

namespace {

// The DP options of an adapter run once the units are known: sample rate, the vote's release
// as a prior phase, the noise multiplier that spends --dp-epsilon over --steps.
Result<DpOptions> adapter_dp(const TrainOptions& config, int64_t units, uint64_t noise_seed) {
    DpOptions dp;
    dp.enabled = true;
    dp.unit_is_file = true;
    dp.clip_norm = config.dp_clip;
    dp.delta = config.dp_delta;
    dp.max_epsilon = config.dp_epsilon;
    dp.noise_draws = config.dp_noise_draws;
    dp.noise_seed = noise_seed;
    dp.prior = {{/*sample_rate=*/1.0, config.dp_choice_noise, /*steps=*/1}};
    if (dp.delta >= 1.0 / static_cast<double>(units)) {
        return Status::invalid_argument("--dp-delta " + std::to_string(dp.delta) +
                                        " is not below 1 / units = 1 / " + std::to_string(units) +
                                        " (files): choose a smaller --dp-delta");
    }
    const double q =
        std::min(1.0, static_cast<double>(config.trainer.batch) / static_cast<double>(units));
    if (config.dp_noise > 0) {
        dp.noise_multiplier = config.dp_noise;
        if (config.dp_epsilon > 0) {
            std::vector<privacy::AccountedPhase> phases = dp.prior;
            phases.push_back({q, dp.noise_multiplier, config.steps});
            const double planned = privacy::epsilon_for(phases, dp.delta);
            if (planned > config.dp_epsilon) {
                return Status::invalid_argument(format_text(
                    "DP budget: %lld steps at noise %.4g and sample rate %.4g, with the style "
                    "vote, spend epsilon %.4g > --dp-epsilon %.4g: lower --steps or --batch, "
                    "raise --dp-noise, or drop --dp-noise",
                    static_cast<long long>(config.steps), dp.noise_multiplier, q, planned,
                    config.dp_epsilon));
            }
        }
    } else if (config.steps > 0) {
        auto sigma = privacy::noise_multiplier_for(config.dp_epsilon, dp.delta, q, config.steps,
                                                   /*max_noise_multiplier=*/1000.0, dp.prior);
        if (!sigma.ok()) return sigma.status().with_prefix("DP budget");
        dp.noise_multiplier = *sigma;
    } else {
        dp.noise_multiplier = 1000.0;  // no step is taken: only the vote is released
    }
    return dp;
}

Status write_adapter(const std::filesystem::path& out, const TrainOptions& config,
                     const model::LoadedModel& base, const std::filesystem::path& base_dir,
                     const AdapterTrainer& trainer, const StyleChoice& choice,
                     model::AdapterKind kind) {
    model::Manifest manifest;
    manifest.format_version = model::kManifestFormatVersionBaseAdapter;
    manifest.kind = model::ModelKind::kAdapter;
    manifest.style = config.style;
    manifest.architecture = base.manifest.architecture;
    manifest.layout = base.manifest.layout;
    manifest.standardization = base.manifest.standardization;
    manifest.training.preset = base.manifest.training.preset;
    manifest.training.steps = trainer.steps_done();
    manifest.training.batch = trainer.options().batch;
    manifest.training.seed = static_cast<int64_t>(trainer.options().seed);
    manifest.training.clips = trainer.clip_count();
    manifest.training.first_loss = trainer.first_loss();
    manifest.training.final_loss = trainer.final_loss();
    model::AdapterRecord record;
    record.kind = std::string(model::adapter_kind_name(kind));
    record.base = base.manifest.style;
    record.base_sha256 = model::base_digest(base.manifest);
    record.init_style = choice.name;
    manifest.adapter = record;
    if (trainer.options().dp.enabled) {
        // Losses are statistics of the private data without noise: a DP bundle withholds them.
        manifest.training.first_loss = 0;
        manifest.training.final_loss = 0;
        const DpOptions& dp = trainer.options().dp;
        model::PrivacyRecord privacy;
        privacy.unit = "file";
        privacy.sample_rate = trainer.sample_rate();
        privacy.noise_multiplier = dp.noise_multiplier;
        privacy.clip_norm = dp.clip_norm;
        privacy.steps = trainer.steps_done();
        privacy.noise_draws = dp.noise_draws;
        privacy.epsilon = trainer.privacy_spent().epsilon;
        privacy.delta = dp.delta;
        privacy.selection = model::SelectionPrivacyRecord{"gaussian_votes", config.dp_choice_noise};
        manifest.privacy = privacy;
    }
    SB_RETURN_IF_ERROR(model::save_model_dir(out, manifest, trainer.ema_tensors()));
    return model::write_base_link(out, base_dir, base.manifest);
}

}  // namespace

Result<TrainReport> run_train_adapter(const TrainOptions& config) {
    at::set_num_threads(config.threads);
    const std::filesystem::path out(config.out_dir);
    SB_ASSIGN_OR_RETURN(const std::filesystem::path checkpoint,
                        checkpoint_for_run(out, config.resume));
    const std::filesystem::path base_dir(config.base_dir);
    auto loaded_base = model::load_model_dir(base_dir);
    if (!loaded_base.ok()) return loaded_base.status().with_prefix("--base");
    model::LoadedModel base = std::move(loaded_base).value();
    if (base.manifest.kind != model::ModelKind::kBase) {
        return Status::invalid_argument("--base " + config.base_dir + " is a " +
                                        std::string(model::model_kind_name(base.manifest.kind)) +
                                        " model, not a base (make one with site_trainer pretrain)");
    }
    SB_ASSIGN_OR_RETURN(model::AdapterKind kind, model::parse_adapter_kind(config.adapter));
    const model::DenoiserConfig& architecture = base.manifest.architecture;
    spdlog::info(
        "train: adapter ({}) of base '{}' ({} public styles); reading {} with the "
        "base's layout and statistics{}",
        config.adapter, base.manifest.style, architecture.styles, config.data_dir,
        config.mirror ? ", with mirror images" : "");
    SB_ASSIGN_OR_RETURN(TrainingSet set, load_training_set_for_base(
                                             config.data_dir, base.layout, base.standardization,
                                             architecture.frames, config.stride, config.mirror));
    AdapterData data{set.features, set.condition, set.clip_files, set.clip_partners};
    const int64_t units = static_cast<int64_t>(
        std::set<int64_t>(set.clip_files.begin(), set.clip_files.end()).size());
    spdlog::info("train: {} clips from {} files; {} adapter parameters", set.features.size(0),
                 units, model::adapter_parameter_count(architecture, kind));

    AdapterTrainerOptions options;
    options.kind = kind;
    options.batch = config.trainer.batch;
    options.lr = config.lr_given ? config.trainer.lr : kAdapterDefaultLr;
    options.cond_dropout = config.trainer.cond_dropout;
    options.velocity_weight = config.trainer.velocity_weight;
    options.position_weight = config.trainer.position_weight;
    options.seed = config.trainer.seed;
    options.loss_window = config.trainer.loss_window;
    options.unit_clips = config.dp_unit_clips;
    StyleChoiceOptions choice_options;
    choice_options.seed = config.trainer.seed;
    if (config.dp_requested) {
        SB_ASSIGN_OR_RETURN(uint64_t noise_seed, load_or_create_noise_seed(out));
        SB_ASSIGN_OR_RETURN(options.dp, adapter_dp(config, units, noise_seed));
        choice_options.noise_multiplier = config.dp_choice_noise;
        choice_options.noise_seed = noise_seed;
    }
    SB_ASSIGN_OR_RETURN(
        StyleChoice choice,
        choose_initial_style(base.denoiser, base.manifest.base_styles, data, choice_options));
    spdlog::info("train: starts from public style '{}' ({} of {} votes{})", choice.name,
                 format_text("%.1f", choice.votes[static_cast<size_t>(choice.row - 1)]), units,
                 config.dp_requested ? ", noisy" : "");
    if (options.dp.enabled) {
        std::vector<privacy::AccountedPhase> phases = options.dp.prior;
        const double q =
            std::min(1.0, static_cast<double>(options.batch) / static_cast<double>(units));
        phases.push_back({q, options.dp.noise_multiplier, config.steps});
        spdlog::info(
            "train: DP-SGD on the adapter per file ({} units, sample rate {:.4g}), "
            "clip {:.4g}, noise multiplier {:.4g}, K = {}, {} clips per unit; with the "
            "style vote {} steps spend epsilon {:.4g} at delta {:.3g}",
            units, q, options.dp.clip_norm, options.dp.noise_multiplier, options.dp.noise_draws,
            options.unit_clips, config.steps, privacy::epsilon_for(phases, options.dp.delta),
            options.dp.delta);
    }
    std::optional<BodyPositions> positions;
    if (options.position_weight > 0) {
        SB_ASSIGN_OR_RETURN(positions, BodyPositions::make(set.layout, set.standardization));
    }
    AdapterTrainer trainer(base.denoiser, base.denoiser->table_style(choice.row), options, data,
                           std::move(positions));
    SB_RETURN_IF_ERROR(util::ensure_directory(out));
    if (config.resume) {
        SB_RETURN_IF_ERROR(read_adapter_checkpoint(checkpoint, trainer));
        spdlog::info("train: resumed at step {}", trainer.steps_done());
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
        const std::string detail =
            options.dp.enabled
                ? format_text("loss %.4f, unit gradient %.3g (%.0f%% clipped)", loss.total,
                              trainer.last_median_norm(), 100.0 * trainer.last_clipped_share())
                : format_text("loss %.4f", loss.total);
        progress.update(trainer.steps_done(), detail, trainer.steps_done() * options.batch,
                        "clips");
        if (config.checkpoint_every > 0 && trainer.steps_done() % config.checkpoint_every == 0 &&
            trainer.steps_done() < config.steps) {
            SB_RETURN_IF_ERROR(write_adapter_checkpoint(checkpoint, trainer));
        }
    }
    SB_RETURN_IF_ERROR(write_adapter_checkpoint(checkpoint, trainer));
    if (stopped) {
        return Status::cancelled("interrupted at step " + std::to_string(trainer.steps_done()) +
                                 " of " + std::to_string(config.steps) +
                                 "; checkpoint written to " + checkpoint.string() +
                                 "; run the same command with --resume to continue");
    }
    SB_RETURN_IF_ERROR(write_adapter(out, config, base, base_dir, trainer, choice, kind));
    if (budget_reason) {
        return Status::cancelled("DP budget: " + *budget_reason + "; the adapter of step " +
                                 std::to_string(trainer.steps_done()) + " is written to " +
                                 out.string() + " with that epsilon");
    }
    TrainReport report;
    report.model = out.string();
    report.style = config.style;
    report.preset = base.manifest.training.preset;
    report.steps = trainer.steps_done();
    report.clips = trainer.clip_count();
    report.first_loss = trainer.first_loss();
    report.final_loss = trainer.final_loss();
    report.seconds = progress.elapsed_seconds();
    report.base = base.manifest.style;
    report.init_style = choice.name;
    report.parameters = model::adapter_parameter_count(architecture, kind);
    if (options.dp.enabled) {
        report.privacy = TrainPrivacy{"file",
                                      trainer.privacy_spent().epsilon,
                                      options.dp.delta,
                                      options.dp.noise_multiplier,
                                      trainer.sample_rate(),
                                      options.dp.clip_norm};
    }
    return report;
}

}  // namespace sb::site
