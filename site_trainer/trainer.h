#pragma once

#include <ATen/core/Tensor.h>
#include <torch/optim/adamw.h>

#include <cstdint>
#include <deque>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "common/diffusion/schedule.h"
#include "common/io/safetensors_torch.h"
#include "common/model/config.h"
#include "common/model/denoiser.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/privacy/rdp.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "site_trainer/body_positions.h"
#include "site_trainer/dp_statistics.h"

// Training of one style's denoiser on standardized clips: the loop that `site_trainer train`
// runs, with exact checkpoints.
//
// Loss (per batch): MSE(x0_hat, x0) + velocity_weight * MSE(dx0_hat, dx0), where d is the
// difference between consecutive frames. The foot-contact flags are feature channels, so the
// x0 term trains them; EDGE's foot-skating term needs differentiable forward kinematics and is
// not used here.
//
// Randomness: the model's initialization, the timesteps, the noise, the condition dropout mask
// and dropout all come from LibTorch's default CPU generator, seeded with `seed`; the data order
// is a seeded permutation per epoch. A checkpoint holds the generator state and the position in
// the data, so a resumed run continues exactly (bit for bit with one thread).
namespace sb::site {

// DP-SGD (Abadi et al. 2016) with Poisson sampling of the privacy unit: each step, every unit
// joins the batch with probability q = batch / units; each joining unit contributes one clip
// (a random clip of its file, for unit "file") with `noise_draws` diffusion times and noises,
// whose losses are averaged before the unit's gradient is clipped to `clip_norm`; Gaussian
// noise of standard deviation noise_multiplier * clip_norm is added to the sum, which is divided
// by the expected batch q * units. The per-unit clip replaces the global gradient clip.
// Accounting: privacy/rdp.h. The unit's sampling, its clip and nothing else depend on a seeded
// std::mt19937_64 per step (recomputed on resume); times and noises on LibTorch's generator.
struct DpOptions {
    bool enabled = false;
    double noise_multiplier = 0;  // sigma: noise std over clip_norm
    double clip_norm = 1.0;       // C: per-unit gradient L2 bound
    double delta = 1e-5;          // the delta epsilon is reported at
    double max_epsilon = 0;       // > 0: no step may take the run's epsilon above it
    bool unit_is_file = true;     // the privacy unit: a file (recording session) or a clip
    int64_t noise_draws = 1;      // K: diffusion times and noises per unit, averaged (DPDM)
    // Mechanisms already run on the same units before training (the DP standardization,
    // dp_statistics.h): the accountant starts with them, so epsilon and the budget cover them.
    std::vector<privacy::AccountedPhase> prior;
    // Seed of the Gaussian noise's own generator and of the Poisson sampling of units, which
    // must be secret: whoever can replay the noise can subtract it, and whoever knows which
    // units a step sampled voids the amplification by sampling (train:
    // load_or_create_noise_seed). nullopt: both come from the published `seed` (tests and
    // benches only).
    std::optional<uint64_t> noise_seed;

    Status validate() const;
};

struct TrainerOptions {
    int64_t batch = 32;            // clips per optimizer step
    double lr = 4e-4;              // AdamW learning rate
    double weight_decay = 0.02;    // AdamW decoupled weight decay
    double grad_clip = 1.0;        // max global gradient L2 norm
    double ema_decay = 0.999;      // EMA of the weights: decay after warm-up
    double cond_dropout = 0.25;    // probability a clip trains with the null condition
    double velocity_weight = 1.0;  // weight of the velocity MSE
    // Weight of a loss on the predicted motion's body-frame joint positions and their
    // frame-to-frame motion (BodyPositions: forward kinematics of the prediction and of the
    // clean clip, MSE in units of kPositionLossUnit); 0: off. Needs the Trainer's BodyPositions;
    // not with DP-SGD.
    double position_weight = 0.0;
    uint64_t seed = 0;     // every random choice of the run
    int loss_window = 20;  // steps averaged for first_loss / final_loss
    // A style-conditioned model (pretrain): probability a clip trains with the null style, so
    // that the base also learns walking of no particular style.
    double style_dropout = 0.1;
    // > 0: the learning rate falls from lr along a half cosine to lr / 10 over this many steps
    // (and stays there); 0: constant. Pretrain sets it to its --steps.
    int64_t lr_decay_steps = 0;
    DpOptions dp;  // DP-SGD; off by default

    Status validate() const;
};

struct StepLoss {
    double total = 0;
    double x0 = 0;
    double velocity = 0;
    double position = 0;  // positions plus their frame-to-frame motion, before position_weight
};

// The unit of the position loss: errors are measured in tenths of a metre, so that a weight of
// 1 puts it on the scale of the feature loss.
constexpr double kPositionLossUnit = 0.1;

// clips [B] of keep flags: true with probability 1 - p (p = 1 drops every condition).
at::Tensor condition_keep_mask(int64_t batch, double drop_probability);

class Trainer {
public:
    // features: [N, T, F] float32, condition: [N, T, C] float32, both standardized, with
    // T == config.frames. Seeds the generator and builds the model.
    // clip_units: [N] the privacy unit (file index) of each clip, for options.dp with unit
    // "file"; empty: every clip is its own unit.
    // positions: the forward kinematics of the training set's features, needed when
    // options.position_weight > 0.
    // clip_styles: [N] each clip's style row (1..config.styles) for a style-conditioned model
    // (config.styles > 0, no DP), empty otherwise.
    Trainer(const model::DenoiserConfig& config, const TrainerOptions& options, at::Tensor features,
            at::Tensor condition, std::vector<int64_t> clip_units = {},
            std::optional<BodyPositions> positions = std::nullopt,
            std::vector<int64_t> clip_styles = {});

    // One optimizer step on the next batch (a DP-SGD step with options.dp).
    StepLoss step();

    // DP-SGD: the privacy spent so far and the sampling rate q; the reason the next step may
    // not be taken (it would pass dp.max_epsilon), or nullopt.
    privacy::PrivacySpent privacy_spent() const { return accountant_.spent(options_.dp.delta); }
    double sample_rate() const { return sample_rate_; }
    int64_t privacy_units() const { return static_cast<int64_t>(unit_clips_.size()); }
    const privacy::RdpAccountant& accountant() const { return accountant_; }
    std::optional<std::string> budget_exhausted() const;

    int64_t steps_done() const { return steps_done_; }
    const model::DenoiserConfig& config() const { return config_; }
    const TrainerOptions& options() const { return options_; }
    model::Denoiser& model() { return model_; }
    int64_t clip_count() const { return features_.size(0); }
    // Mean loss of the first `loss_window` steps (fewer if fewer were taken) and of the last.
    double first_loss() const;
    double final_loss() const;

    // The EMA weights by parameter name (what the model directory publishes).
    bundle::TensorMap ema_weights() const;

    // Everything a resumed run needs, as tensors ("model.*", "ema.*", "adam.*", "rng.state")
    // plus a JSON state (step, data position, loss windows, options and a data fingerprint).
    bundle::TensorMap checkpoint_tensors() const;
    json::Value checkpoint_state() const;
    // Restores a checkpoint taken by a Trainer with the same config, options and data;
    // refuses (naming the difference) otherwise.
    Status restore(const bundle::TensorMap& tensors, const json::Value& state);

    // SHA-256 of the training tensors (shape and bytes): resume refuses other data.
    const std::string& data_fingerprint() const { return fingerprint_; }

private:
    at::Tensor next_batch_indices();
    void set_learning_rate();  // the schedule's rate for the next step (lr_decay_steps)
    StepLoss dp_step();
    void record_loss(const StepLoss& loss);
    void update_ema();

    model::DenoiserConfig config_;
    TrainerOptions options_;
    at::Tensor features_;
    at::Tensor condition_;
    at::Tensor clip_styles_;  // [N] int64 style rows, or undefined
    std::string fingerprint_;
    diffusion::CosineSchedule schedule_;
    model::Denoiser model_{nullptr};
    std::vector<std::pair<std::string, at::Tensor>> parameters_;  // name order
    std::vector<at::Tensor> ema_;                                 // same order
    std::unique_ptr<torch::optim::AdamW> optimizer_;
    int64_t steps_done_ = 0;
    int64_t epoch_ = 0;
    int64_t position_ = 0;                          // next index into the epoch's permutation
    std::vector<int64_t> permutation_;              // of epoch_
    std::vector<double> first_losses_;              // up to loss_window
    std::deque<double> last_losses_;                // the last loss_window
    std::vector<std::vector<int64_t>> unit_clips_;  // DP: the clips of each privacy unit
    double sample_rate_ = 0;                        // DP: q
    privacy::RdpAccountant accountant_;             // DP: the steps taken, composed
    std::optional<BodyPositions> positions_;        // with options_.position_weight > 0
    std::optional<at::Generator> noise_generator_;  // DP: seeded at each step from dp.noise_seed
};

// The standardization of a DP run: released under DP (dp_statistics.h) on the run's units.
struct DpStatisticsRequest {
    DpStatisticsOptions options;
    bool unit_is_file = true;  // the units: files, or clips
    uint64_t noise_seed = 0;   // secret (load_or_create_noise_seed)
};

// A site's clips ready for training: standardized tensors plus what the manifest records.
struct TrainingSet {
    motion::FeatureLayout layout;
    motion::Standardization standardization;
    std::optional<DpStatistics> dp_statistics;  // set when the statistics were released by DP
    at::Tensor features;                        // [N, T, F] float32, standardized
    at::Tensor condition;                       // [N, T, C] float32, standardized
    int64_t files = 0;                          // BVH files the clips come from
    std::vector<int64_t> clip_files;            // [N]: index of the file each clip comes from
    // [N]: index of each clip's left-right mirror image (same file and frames), -1 without one.
    std::vector<int64_t> clip_partners;
    bool fixed_standardization = false;  // the statistics are a base's, not the data's
};

// Loads every BVH of `data_dir` (load_clips: any broken file is an error naming it), cuts clips
// of `frames` frames every `stride` frames at 30 fps (with `mirror`, also of each file's
// left-right mirror image, in the file's privacy unit), computes the standardization over them
// (exactly, or under DP with `dp`) and applies it.
Result<TrainingSet> load_training_set(const std::filesystem::path& data_dir, int64_t frames,
                                      int64_t stride, const DpStatisticsRequest* dp = nullptr,
                                      bool mirror = false);
// The same from clips already in memory.
Result<TrainingSet> make_training_set(const motion::Dataset& dataset,
                                      const DpStatisticsRequest* dp = nullptr);

// The same with a standardization given (not computed from the clips).
Result<TrainingSet> make_training_set(const motion::Dataset& dataset,
                                      const motion::Standardization& standardization);

// A site's clips for an adapter of a base: encoded with the base's layout (every file's skeleton
// must match the base's) and standardized with the base's statistics, so that nothing computed
// from the data is published. `frames` is the base's clip length.
Result<TrainingSet> load_training_set_for_base(const std::filesystem::path& data_dir,
                                               const motion::FeatureLayout& layout,
                                               const motion::Standardization& standardization,
                                               int64_t frames, int64_t stride, bool mirror);

// A checkpoint file: one safetensors file whose "__metadata__" holds {"state": <json>} (see
// Trainer::checkpoint_state). Local to the site; never sent to anyone.
Status write_checkpoint(const std::filesystem::path& path, const Trainer& trainer);
Status read_checkpoint(const std::filesystem::path& path, Trainer& trainer);

// The checkpoint file of a model directory (the site's own: never published).
inline constexpr const char* kCheckpointFileName = "checkpoint.safetensors";
// `out`'s checkpoint path under the rule every training command keeps: --resume needs a
// checkpoint there, and a new run needs `out` to hold neither a checkpoint nor a model.
Result<std::filesystem::path> checkpoint_for_run(const std::filesystem::path& out, bool resume);
// A checkpoint file's tensors and its JSON state (the "state" metadata), bounded on read; the
// file is written 0600 (the owner's: weights and optimizer state of a run on private data).
struct CheckpointFile {
    bundle::TensorMap tensors;
    json::Value state;
};
Status write_checkpoint_file(const std::filesystem::path& path, const bundle::TensorMap& tensors,
                             const json::Value& state);
Result<CheckpointFile> read_checkpoint_file(const std::filesystem::path& path);

}  // namespace sb::site
