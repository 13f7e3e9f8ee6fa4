#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/diffusion/ddim.h"
#include "common/diffusion/kmcg.h"
#include "common/diffusion/windows.h"
#include "common/model/denoiser.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"

// Dual Diffusion Implicit Bridges between two independently trained style models: DDIM-invert a
// motion with its source style's model to the shared latent at t = T-1, DDIM-decode the latent
// with the target style's model (optionally under the keyframe constraint, kmcg.h).
// Ref: Su, Song, Meng, Ermon, "Dual Diffusion Implicit Bridges for Image-to-Image Translation"
// (ICLR 2023); Yin et al. (AAAI 2024) for motion.
//
// Spaces: each model works in its own standardized units. Motions enter and leave in raw units
// (metres, 6D, flags, m/s); the bridge standardizes features and condition with each model's own
// statistics, so the source motion's condition reaches both models in their units and the
// keyframe measurement is the source motion converted raw -> target units. The latent itself is
// the shared N(0, I) space and is not converted.
namespace sb::diffusion {

// What the bridge needs of one style model (a view: the caller keeps them alive).
struct StyleModel {
    std::string style;         // for messages ("happy")
    model::Denoiser denoiser;  // eval mode, parameters frozen
    const motion::FeatureLayout* layout = nullptr;
    const motion::Standardization* standardization = nullptr;
    // A base model is no style of its own (it is bound to the null style): check_bridgeable
    // refuses it. Its adapters (and its public styles, bound) are styles.
    bool is_base = false;
};

// The x0-predictor of one model for a fixed batch of (windowed) conditions over a fixed grid.
// The condition encoder, the cross-attention keys/values of the condition tokens, and the time
// tokens and FiLM vectors of every grid time are computed once here (model::DenoiserCache), not
// at every step. predict_x0 accepts only the grid's times.
class CachedModelDenoiser : public X0Denoiser {
public:
    // condition: [N, W, C] float32, standardized in this model's units. guidance g != 1 is
    // classifier-free guidance on the condition: x0 = x0_null + g (x0_cond - x0_null), where
    // x0_null is the model's prediction with its learned null condition (trained by condition
    // dropout), from one forward of 2N rows per step; g = 1 is the conditional model alone.
    CachedModelDenoiser(model::Denoiser denoiser, const at::Tensor& condition, const DdimGrid& grid,
                        double guidance = 1.0);
    // x_t: [N, W, F] float32 -> x0_hat [N, W, F].
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;

private:
    model::Denoiser denoiser_;
    model::DenoiserCache cache_;  // guided: over [condition; null condition], 2N rows
    double guidance_ = 1.0;
    std::vector<int64_t> timesteps_;
    at::Tensor guided_rows_;  // guided: guided_rows(N)
};

// The rows of a guided forward over N windows: [0 .. N-1, 0 .. N-1] ([2N] int64), the
// conditioned and then the null-condition row of each window, both from the window's one x_t
// (model::DenoiserImpl::decode's `rows`).
at::Tensor guided_rows(int64_t windows);

// Makes the per-window x0-predictor a StyleSampler steps with, from the model, its windowed
// condition [N, W, C] (standardized, this model's units), `grid` and the guidance of the
// condition (as CachedModelDenoiser). Empty: a CachedModelDenoiser. The step batcher
// (batched_steps.h) passes one whose model calls are stacked with those of other transfers
// running at the same time.
using WindowDenoiserFactory = std::function<std::unique_ptr<X0Denoiser>(
    const model::Denoiser& denoiser, const at::Tensor& condition, const DdimGrid& grid,
    double guidance)>;

// Standardization as tensors: (x - mean) / std and back, x [..., F] (or [..., C]) float32.
struct Standardizer {
    at::Tensor feature_mean, feature_std;      // [F]
    at::Tensor condition_mean, condition_std;  // [C]
    explicit Standardizer(const motion::Standardization& s);
    at::Tensor features_to_model(const at::Tensor& raw) const;
    at::Tensor features_to_raw(const at::Tensor& standardized) const;
    at::Tensor condition_to_model(const at::Tensor& raw) const;
};

// One style model bound to a batch of motions' condition signal: inverts motions of that batch
// to latents and decodes latents to motions, in raw units. Long motions are windowed
// (windows.h). Not thread-safe; cheap to build (one pass of the condition encoder plus the time
// embedding of every grid step).
class StyleSampler {
public:
    // condition_raw: [B, T, C] float32 raw condition of the motions this sampler serves.
    // min_overlap: frames shared by neighbouring windows (0: a third of the model's frames).
    // guidance: of the condition, see CachedModelDenoiser (1: none).
    // make_window_denoiser: how the model runs on the windows (empty: CachedModelDenoiser).
    StyleSampler(const StyleModel& model, const at::Tensor& condition_raw, const DdimGrid& grid,
                 int64_t min_overlap = 0, double guidance = 1.0,
                 const WindowDenoiserFactory& make_window_denoiser = {});
    StyleSampler(const StyleSampler&) = delete;  // windowed_ refers to window_denoiser_
    StyleSampler& operator=(const StyleSampler&) = delete;

    // features_raw: [B, T, F] -> latent [B, T, F] at the grid's last level.
    at::Tensor invert(const at::Tensor& features_raw, const StepObserver& observer = {});
    // The same after first noising the motion to grid level `start_level` with `noise`
    // [B, T, F] (x_k = sqrt(ab_k) x0 + sqrt(1 - ab_k) noise, in this model's units); the
    // deterministic inversion continues from there. start_level 0 is invert().
    at::Tensor invert_renoised(const at::Tensor& features_raw, int start_level,
                               const at::Tensor& noise, const StepObserver& observer = {});
    // latent: [B, T, F] -> features [B, T, F] raw. With `measurement` (in this model's units, see
    // keyframe_measurement) and options, KMCG; without, vanilla DDIM.
    at::Tensor decode(const at::Tensor& latent, const KeyframeMeasurement* measurement = nullptr,
                      const KmcgOptions& options = {}, const StepObserver& observer = {});

    const Standardizer& standardizer() const { return standardizer_; }
    const WindowPlan& plan() const { return plan_; }

private:
    Standardizer standardizer_;
    DdimGrid grid_;
    WindowPlan plan_;
    std::unique_ptr<X0Denoiser> window_denoiser_;
    WindowedDenoiser windowed_;
};

// The keyframe measurement for decoding with `target`: the motion channels (not the contact
// flags) of `keyframes[b]` frames of each source motion, in the target model's units; values at
// every frame (KmcgOptions::content reads them all).
//   source_features_raw: [B, T, F] raw; keyframes: B lists of frames in [0, T).
// With `source` (the source model's standardization) and restyle w in [0, 1], the measured
// values are (1 - w) T(raw) + w S(raw), where T and S standardize with the target's and the
// source's statistics: w = 0 keeps the source's poses exactly (the paper's KMCG); w = 1 keeps
// each keyframe's offset from the source style's mean in units of its spread, re-expressed
// around the target style's mean, so a style's typical posture (a crouch, a lean) is not pinned
// onto the other style. Both sets of statistics travel in the published bundles.
KeyframeMeasurement keyframe_measurement(const Standardizer& target,
                                         const motion::FeatureLayout& layout,
                                         const at::Tensor& source_features_raw,
                                         const std::vector<std::vector<int>>& keyframes,
                                         const Standardizer* source = nullptr,
                                         double restyle = 0.0);

// [T * J * 3] world joint positions of a motion (forward kinematics), for keyframes and metrics.
std::vector<double> joint_positions(const motion::Motion& motion);

}  // namespace sb::diffusion
