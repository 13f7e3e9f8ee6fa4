#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "common/io/safetensors.h"
#include "common/model/config.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/util/bundle_limits.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "common/util/status.h"

// manifest.json of a model directory: what a site publishes besides the weights. Torch-free,
// because the coordinator reads manifests that arrive from peers (and the fuzz build parses it).
//
// Format (version 3 with an audit record, else version 2; version 1 is read too: it is version 2
// without "privacy"), one JSON object with exactly these members:
//   "format_version": 2 or 3
//   "style":          name, [a-z0-9][a-z0-9_-]{0,63}
//   "site":           name as style                           (optional: filled by publish)
//   "published_at":   integer, Unix time in ms, UTC            (optional: filled by publish)
//   "architecture":   DenoiserConfig JSON (config.h)
//   "layout":         sb::motion::FeatureLayout JSON (skeleton, fps, channels, contacts)
//   "standardization": sb::motion::Standardization JSON ([F] and [C] arrays)
//   "training":       {"preset", "steps", "batch", "seed", "clips", "first_loss", "final_loss"}
//   "weights_sha256": lower-case hex SHA-256 of weights.safetensors
//   "privacy":        PrivacyRecord JSON (optional: only a DP-SGD model has one; absent = no DP)
//   "audit":          AuditRecord JSON (optional: attached by `publish --audit`; version >= 3)
// Nothing else: in particular no motion data and no free text.
namespace sb::model {

constexpr int64_t kManifestFormatVersion = 3;  // the newest this build reads and writes
// What a manifest without an audit record is written as, so that coordinators that read only
// up to version 2 keep accepting it; publish --audit writes kManifestFormatVersion.
constexpr int64_t kManifestFormatVersionWithoutAudit = 2;
constexpr int64_t kOldestManifestFormatVersion = 1;                     // the oldest it reads
constexpr size_t kMaxManifestBytes = bundle_limits::kMaxManifestBytes;  // util/bundle_limits.h

// How the weights were trained (summary only: no data).
struct TrainingSummary {
    std::string preset;     // "tiny", "small", "paper" or "custom"
    int64_t steps = 0;      // optimizer steps taken
    int64_t batch = 0;      // clips per step
    int64_t seed = 0;       // the run's seed, [0, 2^53]
    int64_t clips = 0;      // training clips
    double first_loss = 0;  // mean loss over the first logging window
    double final_loss = 0;  // mean loss over the last logging window

    bool operator==(const TrainingSummary&) const = default;
};

// How the standardization statistics of a DP bundle were released (site_trainer/
// dp_statistics.h): `releases` Gaussian mechanisms on the same units as DP-SGD, each of
// sensitivity one clip norm, composed into the record's epsilon as the accountant's phase
// (q = 1, noise_multiplier, releases).
struct StatisticsPrivacyRecord {
    std::string mechanism = "gaussian";  // per-unit clipped sums of scaled values, Gaussian noise
    double noise_multiplier = 0;         // sigma of each release
    int64_t releases = 2;                // the means, then the spreads about them
    double mean_clip = 0;                // L2 bound of a unit's scaled mean vector
    double spread_clip = 0;              // L2 bound of a unit's scaled spread vector

    bool operator==(const StatisticsPrivacyRecord&) const = default;
};

// The differential-privacy guarantee of DP-SGD weights (site_trainer/trainer.h): enough to
// recompute epsilon with the same accountant (common/privacy/rdp.h). Signed with the manifest.
// It covers the weights, and the standardization statistics when `statistics` is present
// (then epsilon is of both, composed); the training summary and the reference skeleton are
// computed from the data without noise (docs/privacy.md).
struct PrivacyRecord {
    std::string unit;                            // "file" (a recording session) or "clip"
    std::string mechanism = "sampled_gaussian";  // DP-SGD, Poisson sampling, Gaussian noise
    std::string accountant = "rdp";              // RDP of the sampled Gaussian mechanism
    double sample_rate = 0;                      // q: probability a unit is in a step's batch
    double noise_multiplier = 0;                 // sigma: noise std over the clip norm
    double clip_norm = 0;                        // C: per-unit gradient L2 bound
    int64_t steps = 0;                           // DP-SGD steps taken
    int64_t noise_draws = 1;                     // K: diffusion times per unit and step
    double epsilon = 0;                          // spent, per unit, at delta
    double delta = 0;
    // The statistics' release; absent: they are exact (bundles before it, or --dp-exact-stats).
    std::optional<StatisticsPrivacyRecord> statistics;

    bool operator==(const PrivacyRecord&) const = default;
};

Status validate(const PrivacyRecord& record);
json::Value to_json(const PrivacyRecord& record);
Result<PrivacyRecord> privacy_record_from_json(const json::Value& value);

// The summary of a memorization audit of these weights (`site_trainer audit`, site_trainer/
// audit.h), signed with the manifest when the site attaches it at publish. Numbers only: no
// motion, no file names. Valid only when its verdict follows from its own numbers and
// thresholds (pass iff auc <= max_auc, tpr <= max_tpr and nn_flagged <= max_flagged_share *
// samples) and, in a manifest, its weights_sha256 is the manifest's.
struct AuditRecord {
    std::string verdict;         // "pass" or "fail"
    std::string weights_sha256;  // of the audited weights file
    int64_t seed = 0;            // of the samples, noises and bootstrap
    int64_t samples = 0;         // generated motions compared with the data
    int64_t training_clips = 0;  // members
    int64_t training_files = 0;
    int64_t holdout_clips = 0;  // non-members
    int64_t holdout_files = 0;
    double median_training_cm = 0;  // median over samples of the distance to the nearest clip
    double median_holdout_cm = 0;
    double nn_threshold = 0;  // ratio below which a sample is flagged (held-out calibrated)
    int64_t nn_flagged = 0;   // samples flagged by the nearest-neighbour ratio test
    double auc = 0;           // loss-based membership ROC AUC
    double auc_low = 0;       // its bootstrap interval
    double auc_high = 0;
    double fpr = 0.01;  // the false-positive rate tpr is taken at
    double tpr = 0;     // true-positive rate at fpr
    double tpr_low = 0;
    double tpr_high = 0;
    double max_auc = 0;  // the site's thresholds
    double max_tpr = 0;
    double max_flagged_share = 0;

    bool operator==(const AuditRecord&) const = default;
};

// Ranges, the digest's form, and the verdict against the record's own numbers.
Status validate(const AuditRecord& record);
// The verdict the numbers give: "pass" or "fail".
std::string audit_verdict(const AuditRecord& record);
json::Value to_json(const AuditRecord& record);
Result<AuditRecord> audit_record_from_json(const json::Value& value);

struct Manifest {
    int64_t format_version = kManifestFormatVersionWithoutAudit;
    std::string style;
    std::optional<std::string> site;      // set by publish
    std::optional<int64_t> published_at;  // set by publish, ms since the Unix epoch (UTC)
    DenoiserConfig architecture;
    motion::FeatureLayout layout;
    motion::Standardization standardization;
    TrainingSummary training;
    std::string weights_sha256;            // 64 lower-case hex digits
    std::optional<PrivacyRecord> privacy;  // DP-SGD models only (format version >= 2)
    std::optional<AuditRecord> audit;      // attached by publish (format version >= 3)

    bool operator==(const Manifest&) const = default;
};

// Style and site names follow the one name rule (common/util/names.h); `what` names the field
// in the error ("style").
using util::check_name;

// Every cross-field rule: names, architecture == layout's F and C, standardization sizes
// F and C with finite values and positive stds, bounded finite losses, digest format, an
// audit record of these weights.
Status validate(const Manifest& manifest);

json::Value to_json(const Manifest& manifest);
// The file's bytes: the JSON, indented, keys sorted (deterministic).
std::string serialize_manifest(const Manifest& manifest);

// Strict readers of untrusted input: unknown or missing fields, wrong types, out-of-range
// values and inconsistent sizes are refused with the field named. Errors are kInvalidArgument.
Result<Manifest> manifest_from_json(const json::Value& value);
Result<Manifest> parse_manifest(std::string_view bytes);

// Whether a weights file's tensors are exactly those the architecture implies: every expected
// name present as F32 with the expected shape, nothing else. The error names the first
// extra, missing, mistyped or reshaped tensor.
Status check_weights(const bundle::SafetensorsHeader& weights, const DenoiserConfig& architecture);

}  // namespace sb::model
