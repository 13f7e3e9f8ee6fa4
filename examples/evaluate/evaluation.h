#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "common/diffusion/transfer.h"
#include "common/util/json.h"
#include "common/util/status.h"

// The evaluation protocol of the paper (Yin et al., AAAI 2024, Tables 1 and 2) over a model store
// and held-out motions: every ordered style pair, every method, the metrics of common/metrics.
//
// Per style S (data_root/S/*.bvh, NOT the clips S's model was trained on):
//   clips of the model's length, non-overlapping, in file order; the first `sources` are the
//   transfer inputs, the next `references` the real reference set of S.
// Per ordered pair (A, B) and method m:
//   transferred = A's sources bridged to B (one DDIM inversion with A, decoding with B by m);
//   FMD -> target = Fréchet(dynamics(transferred), dynamics(references of B));
//   FMD -> source = Fréchet(dynamics(transferred), dynamics(references of A));
//   FPD = Fréchet(salient poses(transferred), salient poses(A's sources));
//   cycle L2 = mean per-frame L2 in A's standardized units between A's sources and
//              transferred bridged back to A by the same method (its own keyframes for KMCG).
// dynamics: per-frame joint speed and acceleration magnitudes (FK, metres, the layout's fps);
// salient poses: hip-centred joint positions at the keyframes (local maxima of summed joint
// acceleration, `fpd_poses` per 150 frames, min gap as KMCG's), detected on each motion itself.
// posture classifier (path-free): each clip's mean body-frame pose (joints minus the root,
//   heading removed, metres), labelled with the style of the nearest centroid of the styles'
//   reference clips; its leave-one-out accuracy on the references is printed beside it.
// FPD (unpinned) = Fréchet(poses of transferred, poses of A's sources) at the same frames of
//   each source: its salient frames (2 x `fpd_poses` per 150, min gap half KMCG's) that are more
//   than half a min gap away from every KMCG keyframe, i.e. content that KMCG did not pin.
namespace sb::eval {

struct EvaluationOptions {
    std::filesystem::path data_root;  // one directory of held-out .bvh files per style
    std::filesystem::path store;      // model store (store/models/<style>/<version>/)
    std::vector<std::string> styles;  // empty: every style with both data and a model
    std::vector<diffusion::TransferMethod> methods = {diffusion::TransferMethod::kVanilla,
                                                      diffusion::TransferMethod::kKmcg};
    int sources = 32;     // transfer inputs per style
    int references = 64;  // real reference clips per style (after the sources)
    int batch = 32;       // clips per sampler batch
    bool cycle = true;    // also bridge back for cycle consistency
    // Also a "generated" row: the target model sampled from noise on each source's path (no
    // inversion, no keyframes), what the path alone gives: the reference for FMD and FPD.
    bool generated = false;
    // Also a "restyled" row: every frame of each source restyled as KMCG's measurement is
    // (keyframe_measurement at transfer.keyframe_restyle), no diffusion: what a transfer that
    // kept all of the source's content in the target's statistics would score.
    bool restyled = false;
    // Also each style's own samples: its model sampled from noise on its sources' paths (the
    // model conditioned on the path alone, guidance 1, the whole grid), scored against its own
    // references: what a site's model makes of its style (FMD, posture, acceleration).
    bool own = false;
    // Also each style's memorization audit (site_trainer audit): the model against
    // audit_root/<style>/train (its training files) and audit_root/<style>/held (files of the
    // style it was not trained on), with the audit's defaults and transfer.seed. Empty: none.
    std::filesystem::path audit_root;
    double fpd_poses = 5.0;               // salient poses per 150 frames for FPD
    diffusion::TransferOptions transfer;  // steps, keyframes, gap, alpha, seed (method ignored)
    // Also rerun every pair (no cycle, no generated row) at each of these DDIM step counts and
    // report FMD to the target and the mean joint acceleration per count: a sound bridge does
    // not get worse with finer solving. Empty: no sweep.
    std::vector<int> steps_sweep;

    Status validate() const;
};

// Name of the optional reference row (EvaluationOptions::generated) beside the methods.
inline constexpr const char* kGeneratedRow = "generated";
// Name of the optional row of statistics-only restyles (EvaluationOptions::restyled).
inline constexpr const char* kRestyledRow = "restyled";
// Name of the row of the untransferred sources themselves: the floor every transfer is judged
// against (its FMD to the target is how far the input already was).
inline constexpr const char* kSourceRow = "source";

// Per-channel statistics of the latents a model's DDIM inversion gives for its style's
// sources, summarized over the feature channels. A latent that another model can decode looks
// like white N(0, I) noise: mean 0, standard deviation 1, lag-1 autocorrelation 0.
struct LatentStats {
    double mean_abs_mean = 0;  // mean over channels of |mean over clips and frames|
    double rms_std = 0;        // square root of the mean over channels of the variance
    double max_std = 0;        // the largest channel standard deviation
    int max_std_channel = -1;  // its feature index
    double mean_lag1 = 0;      // mean over channels of the lag-1 autocorrelation over frames
    double max_lag1 = 0;       // the largest channel lag-1 autocorrelation
};
// latents: [N, T, F]. Throws on fewer than 2 frames.
LatentStats latent_stats(const at::Tensor& latents);

struct MethodMetrics {
    double fmd_target = 0;       // FMD of the transferred motions to the target's references
    double fmd_source = 0;       // ... to the source's references
    double fmd_body_target = 0;  // the same on body-frame dynamics (without the path)
    double fmd_body_source = 0;
    double fpd = 0;           // FPD of the transferred motions to their sources
    double fpd_unpinned = 0;  // ... at salient source frames away from KMCG's keyframes
    double cycle_l2 = 0;      // mean per-frame L2, standardized units (0 without cycle)
    double foot_skating = 0;  // m/s, mean over transferred motions
    double mean_speed = 0;    // m/s, mean joint speed of the transferred motions (FMD's rows)
    double mean_accel = 0;    // m/s^2, mean joint acceleration magnitude (FMD's rows)
    // Paired hip-centred pose error (cm): mean joint distance between each transfer and its
    // source at the source's salient frames away from KMCG's keyframes (content not pinned).
    double pose_error_cm = 0;
    // The same at KMCG's keyframes themselves (what KMCG pins; information, not a check).
    double pose_error_keyframes_cm = 0;
    double target_share = 0;  // share of the motions the posture classifier labels the target
    double seconds = 0;       // wall time of this method's transfers (and cycles)
};

struct PairResult {
    std::string from;
    std::string to;
    double fmd_untransferred = 0;  // FMD of the untouched sources to the target's references
    double fmd_body_untransferred = 0;
    // Mean joint distance (cm, over all joints, the root at 0 as in the pose error) between the
    // source's and the target's reference mean body-frame postures: the pose error a transfer
    // that changed nothing but the mean posture to the target's would score.
    double posture_shift_cm = 0;
    LatentStats latent;                            // of the source model's inversion
    std::map<std::string, MethodMetrics> methods;  // by row name (methods, source, generated)
};

struct StyleSummary {
    std::string style;
    int64_t version = 0;
    int64_t training_clips = 0;  // from the manifest
    int clips = 0;               // held-out clips available
    int sources = 0;
    int references = 0;
    double fmd_real = 0;  // FMD of the sources to the references (same style, the floor)
    double fmd_body_real = 0;
    double foot_skating = 0;  // of the real sources, m/s
    double mean_speed = 0;    // m/s, mean joint speed of the references
    double mean_accel = 0;    // m/s^2, mean joint acceleration magnitude of the references
    // Leave-one-out accuracy of the posture classifier on this style's references.
    double posture_loo = 0;
    // The model's kind ("style", "adapter") and, for an adapter, its base and starting style.
    std::string kind = "style";
    std::string base;
    std::string init_style;
    // EvaluationOptions::own: the model's own samples on its sources' paths.
    bool has_own = false;
    double own_fmd = 0;         // FMD of the samples to this style's references
    double own_body_fmd = 0;    // the same on body-frame dynamics
    double own_share = 0;       // share the posture classifier labels this style
    double own_mean_speed = 0;  // m/s
    double own_mean_accel = 0;  // m/s^2
    // EvaluationOptions::audit_root: the membership audit (AUC with its 95 % bootstrap interval
    // over files, TPR at 1 % FPR) and the copy test (share of samples flagged), and its verdict.
    bool has_audit = false;
    double audit_auc = 0, audit_auc_low = 0, audit_auc_high = 0;
    double audit_tpr = 0;
    double audit_flagged_share = 0;
    std::string audit_verdict;
    LatentStats latent;  // of this style's model inverting this style's sources
};

// One row of the step sweep: a method at a step count, over every pair.
struct SweepRow {
    int steps = 0;
    std::string method;
    double fmd_target = 0;           // mean over pairs
    double mean_accel = 0;           // m/s^2, mean over pairs
    std::vector<double> pair_fmd;    // per pair, in EvaluationResult::pairs order
    std::vector<double> pair_accel;  // per pair
};

struct EvaluationResult {
    EvaluationOptions options;
    int frames = 0;  // clip length (the models')
    double fps = 0;
    std::vector<StyleSummary> styles;
    std::vector<PairResult> pairs;
    std::map<std::string, MethodMetrics> mean;  // over pairs, by method name
    std::vector<SweepRow> sweep;                // EvaluationOptions::steps_sweep
};

// Progress lines ("happy -> sad: kmcg ...") go to `log`.
Result<EvaluationResult> evaluate(const EvaluationOptions& options,
                                  const std::function<void(const std::string&)>& log = {});

json::Value to_json(const EvaluationResult& result);
// The protocol, Table 1, Table 2, the per-pair table and the checks, as text.
std::string format_report(const EvaluationResult& result);
// The checks alone: per method, joint acceleration against the real styles', FMD against the
// untransferred sources', the posture classifier's share, FMD not rising from 20 to 100 steps
// (when swept); KMCG's pose error and acceleration against vanilla's.
std::string format_checks(const EvaluationResult& result);

}  // namespace sb::eval
