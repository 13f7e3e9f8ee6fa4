#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/model/manifest.h"
#include "common/motion/skeleton.h"
#include "common/privacy/membership.h"
#include "common/util/json.h"
#include "common/util/status.h"

// The memorization audit a site runs before it publishes (`site_trainer audit`): does the model
// reproduce its training recordings, and can its losses tell them from recordings it never saw?
// An empirical check, a lower bound on what the weights leak (docs/privacy.md); DP-SGD's
// epsilon is the bound.
//
// 1. Copies (Carlini et al., "Extracting Training Data from Diffusion Models", USENIX Security
//    2023, section 4): `samples` motions drawn from the model by DDIM from fresh noise on the
//    root paths of random training clips (what `evaluate --generated` does). Distance between
//    two clips: joint positions by forward kinematics in the root-aligned body frame (every
//    joint minus the root, heading removed, metres), RMS joint distance within each temporal
//    window of `window_frames` (half-overlapping) and each body part (the chains of the
//    skeleton between branchings: legs, arms, spine, head), and the WORST (largest) of those,
//    as Carlini et al. take the largest of their image tiles' distances: two clips are close only
//    if every part is close at every moment. The ratio test: a sample's distance to its nearest
//    training clip over the mean distance to its `neighbours` nearest training clips; flagged
//    below the threshold that only `nn_quantile` of the held-out clips (real motions of the style
//    the model never saw, compared with the training clips the same way) fall below.
// 2. Membership (Carlini et al. 2023, section 6, the loss threshold attack): each training and
//    held-out clip's denoising loss (train's x0 + velocity MSE, condition kept) at the
//    diffusion times `loss_times`, `noise_draws` noises each, averaged. The score is calibrated
//    for each clip's difficulty (Watson et al., "On the Importance of Difficulty Calibration in
//    Membership Inference Attacks", ICLR 2022) by a data-free reference, the same architecture
//    as train initialized it from the manifest's seed, on the same noisy inputs:
//    score = log(reference loss / model loss), how far training lowered the clip's loss. The raw
//    -loss would also measure the standardization statistics (computed from the training clips)
//    and any shift between the two sets of files: measured here, a 1-step model's raw AUC was
//    0.74 on synthetic files. ROC AUC and the TPR at `fpr` with bootstrap intervals resampled
//    by file (privacy/membership.h); the raw AUC is reported beside them.
// Verdict: pass iff AUC <= max_auc, TPR <= max_tpr and the flagged share <= max_flagged_share.
// Every random choice comes from `seed`.
namespace sb::site {

struct AuditOptions {
    std::filesystem::path model_dir;     // a model directory written by train
    std::filesystem::path training_dir;  // the .bvh files the model was trained on
    std::filesystem::path holdout_dir;   // .bvh files of the same style it was NOT trained on
    std::filesystem::path base_dir;      // an adapter's base (empty: the adapter's base.json)
    int stride = 8;                      // frames between clip starts: train's --stride
    int samples = 64;                    // generated motions
    int ddim_steps = 50;                 // DDIM steps per sample (eta = 0)
    int window_frames = 30;              // frames per distance window (>= the clip: one window)
    int neighbours = 50;                 // k of the ratio test (at most the training clips)
    double nn_quantile = 0.01;           // share of held-out clips the threshold flags
    std::vector<int64_t> loss_times = {20, 100, 250};  // diffusion times of the loss test
    int noise_draws = 4;                               // noises per clip and time
    double fpr = 0.01;                                 // false-positive rate the TPR is read at
    int bootstrap = 1000;                              // bootstrap resamples
    uint64_t seed = 0;                                 // samples, noises, bootstrap
    int batch = 32;                                    // clips per model call
    double max_auc = 0.6;                              // verdict thresholds, set by the site
    double max_tpr = 0.1;
    double max_flagged_share = 0.05;

    Status validate() const;
};

struct AuditReport {
    AuditOptions options;
    std::string style;
    int64_t parameters = 0;
    std::optional<model::PrivacyRecord> privacy;  // the model's DP record, if any
    int frames = 0;                               // clip length
    int64_t training_clips = 0, training_files = 0;
    int64_t holdout_clips = 0, holdout_files = 0;
    std::vector<std::string> body_parts;  // each part named by its first joint
    int windows = 0;                      // temporal windows per clip

    // Per sample: distances (cm) to the nearest training and held-out clip, and the ratio.
    std::vector<double> nearest_training_cm, nearest_holdout_cm, ratio;
    double nn_threshold = 0;
    int64_t nn_flagged = 0;
    double closer_to_training_share = 0;  // samples nearer a training than a held-out clip
    double median_holdout_ratio = 0;      // of the held-out clips (calibration), for context

    privacy::MembershipResult membership;
    std::vector<double> auc_by_time;  // [loss_times.size()]
    double mean_loss_training = 0, mean_loss_holdout = 0;
    double uncalibrated_auc = 0;  // of -loss alone, for comparison

    model::AuditRecord record;          // what publish --audit attaches (verdict included)
    std::vector<std::string> failures;  // why the verdict is fail (empty: pass)
};

// Runs the audit. Errors: a model directory that does not load; data that does not match the
// model's skeleton and layout; training data that is not what the model was trained on (its
// standardization differs from the manifest's); held-out clips that also occur in the training
// data; fewer than 2 files on either side; invalid options. `log` gets progress lines.
Result<AuditReport> run_audit(const AuditOptions& options,
                              const std::function<void(const std::string&)>& log = {});

json::Value to_json(const AuditReport& report);
std::string format_audit_report(const AuditReport& report);

// The largest audit summary file publish reads.
constexpr uint64_t kMaxAuditSummaryBytes = 64 * 1024;

// The manifest (model directory bytes) with the audit summary (the JSON `audit --out` writes)
// in its "audit" member, at the current format version, so that publish signs it with the
// manifest. Refuses a summary that does not parse, is not of these weights, or failed.
Result<std::string> attach_audit_summary(std::string_view manifest_bytes,
                                         std::string_view summary_json);

// The body parts of a skeleton: every non-root joint, grouped into the chains between
// branchings (a joint starts a part when its parent is the root or has several children).
// Returns per part the joint indices (>= 1), in skeleton order.
std::vector<std::vector<int>> body_parts(const motion::Skeleton& skeleton);

// The audit's distance between two clips of `frames` frames in the body frame
// (metrics::body_frame_positions of J joints: [frames * (J-1) * 3], metres): the largest, over
// windows of `window_frames` (start every half window, the last one flush with the end) and
// body parts (joint indices >= 1), of the RMS joint distance. Metres.
double worst_window_part_distance(const std::vector<double>& a, const std::vector<double>& b,
                                  int frames, const std::vector<std::vector<int>>& parts,
                                  int window_frames);

}  // namespace sb::site
