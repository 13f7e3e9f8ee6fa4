#pragma once

#include <ATen/core/Tensor.h>
#include <torch/optim/adam.h>

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/diffusion/schedule.h"
#include "common/io/safetensors_torch.h"
#include "common/model/denoiser.h"
#include "common/privacy/rdp.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "site_trainer/body_positions.h"
#include "site_trainer/trainer.h"

// Training of a site adapter: a style of a frozen, style-conditioned base model (pretrain), from
// the site's clips standardized with the base's statistics. Only the adapter's tensors train
// (model/config.h AdapterKind: the style vector, and with kFilm every layer's FiLM offsets); the
// base's weights never change, so the published update is the adapter alone.
//
// DP-SGD on the adapter (Abadi et al. 2016): each step samples every privacy unit (a file)
// independently with probability q = batch / units; a joining unit contributes `unit_clips`
// random clips of its file, each with its left-right mirror image when the data has one, each
// at `noise_draws` diffusion times and noises; the unit's gradient is the mean over those rows
// (averaged before clipping: DPDM's noise multiplicity, and the augmentation), clipped to
// clip_norm, summed over units, noised (std noise_multiplier x clip_norm) and divided by the
// expected batch q x units. Per-row gradients are exact and cost one backward pass: every row
// gets its own copy of the adapter's tensors (the base mixes no rows), so the gradient of a
// row's copy is that row's gradient. Yaw rotation is not an augmentation here: the features and
// the condition are in the root's heading frame, so a motion and its yaw-rotated copy encode
// to the same clip (motion/features.h).
//
// Randomness: diffusion times, noises and condition dropout from LibTorch's default generator,
// seeded with the public `seed`; the units' sampling, the clips a unit contributes and the
// Gaussian noise from per-step generators of the secret dp.noise_seed, so nothing about them
// needs saving and a resumed run draws the same. A checkpoint holds the adapter, its EMA, Adam's
// moments, the default generator's state (of the public seed) and the position in the data:
// nothing of the secret seed, and it is written 0600 (write_checkpoint_file).
namespace sb::site {

struct AdapterTrainerOptions {
    model::AdapterKind kind = model::AdapterKind::kFilm;  // what trains
    int64_t batch = 32;            // clips per step; DP: expected units per step (q = batch/units)
    double lr = 2e-3;              // Adam learning rate of the adapter's tensors
    double grad_clip = 1.0;        // without DP: max global gradient L2 norm
    double ema_decay = 0.99;       // EMA of the adapter: decay after warm-up
    double cond_dropout = 0.25;    // probability a row trains with the null condition (path)
    double velocity_weight = 1.0;  // weight of the velocity MSE
    double position_weight = 1.0;  // weight of the body-frame joint position loss (0: off)
    uint64_t seed = 0;             // the public seed: diffusion times, noises, dropout, order
    int loss_window = 20;          // steps averaged for first_loss / final_loss
    int64_t unit_clips = 2;        // DP: clips a joining unit contributes per step
    DpOptions dp;                  // DP-SGD on the adapter (noise_draws: K); off by default

    Status validate() const;
};

struct AdapterData {
    at::Tensor features;              // [N, T, F] float32, standardized with the base's statistics
    at::Tensor condition;             // [N, T, C] float32, the same
    std::vector<int64_t> clip_files;  // [N]: the privacy unit (file) of each clip
    std::vector<int64_t> partners;    // [N]: index of each clip's mirror image, or -1
};

class AdapterTrainer {
public:
    // base: the frozen base (eval mode, parameters not requiring grad; config.styles > 0).
    // init: the style the adapter starts from (a row of the base's table), its FiLM offsets 0,
    // its low-rank updates 0 (each "up" 0, each "down" random from the public seed).
    // positions: needed when options.position_weight > 0.
    AdapterTrainer(model::Denoiser base, const model::StyleCondition& init,
                   const AdapterTrainerOptions& options, AdapterData data,
                   std::optional<BodyPositions> positions = std::nullopt);

    StepLoss step();

    // Each unit's gradient of its mean loss with respect to the adapter, at the adapter's current
    // values: the rows `indices` ([R] int64 clips of the data) are unit-major in `units` groups
    // of equal size, with diffusion times t [R] int64, noises [R, T, F] and condition keep flags
    // [R] bool. Returns [units, P] float32, P the adapter's parameters flattened in
    // parameters()' order. One backward pass (the class comment).
    at::Tensor unit_gradients(const at::Tensor& indices, const at::Tensor& t,
                              const at::Tensor& noise, const at::Tensor& keep, int64_t units,
                              StepLoss* summary = nullptr);
    // The mean loss of rows `indices` under the adapter's current values (same inputs as
    // unit_gradients), differentiable in the adapter: what unit_gradients differentiates per unit.
    at::Tensor mean_loss(const at::Tensor& indices, const at::Tensor& t, const at::Tensor& noise,
                         const at::Tensor& keep);
    // The adapter's trainable tensors: style_embedding, then film_scale and film_shift (kFilm,
    // kLowRank), then ff_down, ff_up, out_down and out_up (kLowRank).
    std::vector<at::Tensor> parameters() const;

    int64_t steps_done() const { return steps_done_; }
    int64_t clip_count() const { return data_.features.size(0); }
    int64_t privacy_units() const { return static_cast<int64_t>(unit_clips_.size()); }
    double sample_rate() const { return sample_rate_; }
    const AdapterTrainerOptions& options() const { return options_; }
    privacy::PrivacySpent privacy_spent() const { return accountant_.spent(options_.dp.delta); }
    // The reason the next DP step may not be taken (over dp.max_epsilon), or nullopt.
    std::optional<std::string> budget_exhausted() const;
    double first_loss() const;
    double final_loss() const;
    // DP: the median per-unit gradient norm of the last step and the share of units clipped
    // (what --dp-clip is chosen from); 0 before the first step.
    double last_median_norm() const { return last_median_norm_; }
    double last_clipped_share() const { return last_clipped_share_; }

    // The EMA of the adapter, as the style it gives the base ([1, ...] tensors).
    model::StyleCondition ema_style() const;
    // The adapter's tensors under their published names (model_dir.h adapter_tensor_map).
    bundle::TensorMap ema_tensors() const;

    bundle::TensorMap checkpoint_tensors() const;
    json::Value checkpoint_state() const;
    // Restores a checkpoint of a run with the same options and data; refuses others.
    Status restore(const bundle::TensorMap& tensors, const json::Value& state);

private:
    // Per-row loss [R] (x0 + velocity + position terms) of rows `indices` under `style`.
    at::Tensor row_losses(const at::Tensor& indices, const at::Tensor& t, const at::Tensor& noise,
                          const at::Tensor& keep, const model::StyleCondition& style,
                          StepLoss& summary);
    StepLoss plain_step();
    StepLoss dp_step();
    void update_ema();

    model::Denoiser base_;
    AdapterTrainerOptions options_;
    AdapterData data_;
    std::optional<BodyPositions> positions_;
    diffusion::CosineSchedule schedule_;
    std::string fingerprint_;
    // The trainable tensors in kParameterNames' order ([1, ...], requires grad): the style
    // embedding, with kFilm and kLowRank the FiLM offsets, with kLowRank the low-rank updates.
    std::vector<at::Tensor> params_;
    std::vector<at::Tensor> ema_;  // parameters() order
    std::unique_ptr<torch::optim::Adam> optimizer_;
    int64_t steps_done_ = 0;
    int64_t epoch_ = 0;
    int64_t position_ = 0;
    std::vector<int64_t> permutation_;
    std::vector<double> first_losses_;
    std::deque<double> last_losses_;
    std::vector<std::vector<int64_t>> unit_clips_;  // DP: each unit's clips (not mirror images)
    double sample_rate_ = 0;
    privacy::RdpAccountant accountant_;
    double last_median_norm_ = 0;
    double last_clipped_share_ = 0;
};

// A checkpoint file of an adapter run (safetensors with {"state": ...} metadata), as
// write_checkpoint / read_checkpoint of trainer.h.
Status write_adapter_checkpoint(const std::filesystem::path& path, const AdapterTrainer& trainer);
Status read_adapter_checkpoint(const std::filesystem::path& path, AdapterTrainer& trainer);

// Which public style of the base a site's adapter starts from: each unit (file) votes for the
// style under which its clips' denoising loss is lowest (up to `clips_per_unit` clips, at fixed
// diffusion times and noises from `seed`); the most votes win. With noise_multiplier > 0 the
// vote counts are released by a Gaussian mechanism (sensitivity 1: a unit adds or removes one
// vote; noise from `noise_seed`), whose cost DP accounts as one phase (q 1, that sigma, 1 step).
struct StyleChoiceOptions {
    int64_t clips_per_unit = 4;
    std::vector<int64_t> times = {100, 300, 500};  // diffusion times of the loss
    uint64_t seed = 0;
    double noise_multiplier = 0;  // 0: exact counts (no DP)
    uint64_t noise_seed = 0;
};
struct StyleChoice {
    int64_t row = 0;             // the chosen style's row in the base's table (1..S)
    std::string name;            // its name
    std::vector<double> votes;   // per public style (table order), noisy under DP
    std::vector<double> losses;  // per public style: mean loss over the units' clips (local only)
};
Result<StyleChoice> choose_initial_style(model::Denoiser& base,
                                         const std::vector<std::string>& style_names,
                                         const AdapterData& data,
                                         const StyleChoiceOptions& options);

}  // namespace sb::site
