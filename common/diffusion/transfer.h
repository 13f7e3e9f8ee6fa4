#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "common/diffusion/bridge.h"
#include "common/model/model_dir.h"
#include "common/motion/motion.h"
#include "common/util/status.h"

// Style transfer of one motion of any length between two style models: the function both the
// coordinator's server (remote transfers) and `coordinator transfer --store` (local) call.
namespace sb::diffusion {

enum class TransferMethod {
    kVanilla,     // DDIB: invert with the source model, decode with the target model
    kProjection,  // + keyframe entries replaced by the noised measurement (ablation)
    kKmcg,        // + the manifold constraint gradient (the paper's method)
};
std::string_view transfer_method_name(TransferMethod method);  // "vanilla", "projection", "kmcg"
Result<TransferMethod> parse_transfer_method(std::string_view name);
std::string_view measurement_noise_name(MeasurementNoise noise);  // "fresh", "predicted"
Result<MeasurementNoise> parse_measurement_noise(std::string_view name);
// The options of a transfer. The defaults are what docs/transfer.md lists and what every
// command's help shows; the measurements each was chosen on are in docs/transfer-quality.md.
struct TransferOptions {
    TransferMethod method = TransferMethod::kKmcg;
    // DDIM steps of the whole grid: one grid for inversion and decoding, of which
    // the levels at or below invert_time run each way.
    int steps = 100;
    double keyframes = 5.0;  // KMCG keyframes per 150 frames
    int min_gap = 15;        // minimum frames between two keyframes
    // KMCG's step (alpha / ||r||) grad ||r||^2 at kAlphaReferenceSteps DDIM steps (each of S
    // steps takes alpha * kAlphaReferenceSteps / S, see kmcg_options).
    double alpha = 0.1;
    int blend_frames = 14;  // frames a keyframe's projection fades over (0: hard)
    // How far the keyframe poses move from the source's raw poses towards their offsets from
    // the source style's statistics re-expressed in the target's (keyframe_measurement): 0
    // is the paper's KMCG (the source's poses exactly), 1 the full restyle.
    double keyframe_restyle = 0.75;
    // KMCG's content weight (KmcgOptions::content): each decoding step's clean estimate
    // moves this share of the way to the restyled source at every frame, not only at the
    // keyframes. 0 is the paper's KMCG.
    double content = 0.4;
    // What the projected keyframe entries are noised with (kFresh: MCG's fresh noise).
    MeasurementNoise measurement_noise = MeasurementNoise::kFresh;
    // Diffusion time up to which the source motion is noised with seeded fresh noise
    // before the deterministic DDIM inversion continues from the grid level at or below it.
    // 0: the paper's DDIB (deterministic from the clean motion).
    int64_t renoise_time = 200;
    // Classifier-free guidance of the target model's decoding on the path (the condition):
    // x0 = x0_null + g (x0_path - x0_null), with the null condition every model learns
    // by condition dropout. 1: the path-conditioned model alone (the paper). The output's path
    // is the source's whatever g is (it is the condition, not a feature).
    double path_guidance = 0.4;
    // Diffusion time the source is inverted to and the target model decodes from:
    // the grid's levels at or below it (999: the whole grid to pure noise, the paper's DDIB).
    int64_t invert_time = 400;
    uint64_t seed = 0;           // of the projection and renoise noise; same seed, same output
    int64_t window_overlap = 0;  // frames shared by neighbouring windows (0: a third of a clip)

    Status validate() const;
};

// The DDIM step count at which TransferOptions::alpha is the per-step KMCG step; at S steps
// each step takes alpha * kAlphaReferenceSteps / S, so the total correction does not grow with
// the step count (the paper's constant per-step alpha is the same at 50 steps).
inline constexpr double kAlphaReferenceSteps = 50.0;

// The sampler switches of `method` with the step, blend and seed of `options` (whose own
// method is ignored, so one TransferOptions serves every method of an evaluation).
KmcgOptions kmcg_options(TransferMethod method, const TransferOptions& options);

// The grid a transfer inverts and decodes on: `full` (the options.steps grid over the whole
// schedule) up to its level at or below options.invert_time (at least level 1).
DdimGrid transfer_grid(const DdimGrid& full, const TransferOptions& options);

// The grid level a transfer's inversion starts from: the level at or below
// options.renoise_time, 0 when renoising is off.
int renoise_level(const DdimGrid& grid, const TransferOptions& options);

// The source latent of a transfer: the deterministic DDIM inversion of features_raw [B, T, F]
// with `source`, after noising to options.renoise_time when it is above 0 (noise from a
// generator seeded by options.seed and `stream`, so batches of one evaluation differ).
at::Tensor source_latent(StyleSampler& source, const at::Tensor& features_raw, const DdimGrid& grid,
                         const TransferOptions& options, uint64_t stream = 0,
                         const StepObserver& observer = {});

// The bridge's view of a loaded model directory (which must outlive the view).
StyleModel style_model(const model::LoadedModel& loaded);

// A model's mean motion: its clean prediction from pure noise at the last diffusion time
// (x_T = 0, t = T - 1), the model's estimate of E[x0 | style] in raw units; with `on_path`, of
// E[x0 | path, style] on the path of condition_raw, else with the learned null condition (the
// style's motion over all the paths it was trained on). condition_raw: [B, T, C] -> [B, T, F].
at::Tensor model_mean_motion(const StyleModel& model, const at::Tensor& condition_raw, bool on_path,
                             int64_t window_overlap = 0);

// The keyframe measurement of a transfer from `source` to `target` (keyframe_measurement, in the
// target's units, restyled by options.keyframe_restyle). Two models with the same
// standardization (adapters of one base) cannot be told apart by their statistics, so there the
// restyle moves the source's raw features by keyframe_restyle times the difference of the two
// models' own mean motions (model_mean_motion, null condition), averaged over frames per
// channel: the target style's mean posture less the source style's, as the models learned them
// from their data (the statistics of that data are not published).
//   features_raw: [B, T, F], condition_raw: [B, T, C]; keyframes: B lists of frames.
KeyframeMeasurement transfer_measurement(const StyleModel& source, const StyleModel& target,
                                         const at::Tensor& features_raw,
                                         const at::Tensor& condition_raw,
                                         const std::vector<std::vector<int>>& keyframes,
                                         const TransferOptions& options);

// Empty-message ok when the two models can be bridged: identical skeleton (joint names and
// parents, compatible offsets) and feature layout; otherwise InvalidArgument naming the first
// difference ("source 'happy' and target 'sad' differ: joint 7 is ...").
Status check_bridgeable(const StyleModel& source, const StyleModel& target);

// Reports progress: phase "invert" or "decode", steps done of total.
using TransferProgress = std::function<void(std::string_view phase, int done, int total)>;

// Transfers `motion` from the source model's style to the target model's. The motion must be on
// a skeleton with the layout's joint names and parents (any offsets, any frame rate: it is
// resampled to the layout's rate, 30 fps) and at least 8 frames long there. The result is on the
// motion's own skeleton, at the layout's frame rate, with as many frames as the resampled input,
// its root path taken from the input (the condition both models see).
// Errors: InvalidArgument for options, a motion or models that do not fit (naming the cause).
// Threading: no shared mutable state; concurrent calls on the same models are fine.
// window_denoisers: how the models run (empty: on this thread; a StepBatcher's, batched_steps.h:
// stacked with the other transfers that use the same batcher).
Result<motion::Motion> transfer_motion(const StyleModel& source, const StyleModel& target,
                                       const motion::Motion& motion, const TransferOptions& options,
                                       const TransferProgress& progress = {},
                                       const WindowDenoiserFactory& window_denoisers = {});

// The KMCG keyframes of a motion (at its own frame rate): local maxima of summed joint
// acceleration, `per_150_frames` per 150 frames, `min_gap` apart.
std::vector<int> motion_keyframes(const motion::Motion& motion, double per_150_frames, int min_gap);

constexpr int kMinTransferFrames = 8;

}  // namespace sb::diffusion
