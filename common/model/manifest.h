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
//   "kind":           "base" or "adapter" (version >= 4; absent: a model of one style)
//   "styles":         a base's public styles, names in style-table order (kind "base" only)
//   "adapter":        AdapterRecord JSON (kind "adapter" only)
// Nothing else: in particular no motion data and no free text.
//
// Kinds. A style model (no "kind") is a denoiser of one style trained from scratch. A base
// (`site_trainer pretrain`) is one style-conditioned denoiser (architecture.styles > 0) trained
// on public motion capture of several styles, with the standardization of that public data. An
// adapter (`train --base`) is a site's style for one base: its weights file holds only the
// adapter's tensors (config.h adapter_tensors), the base's stay frozen; its architecture, layout
// and standardization are the base's own (so no statistic of the private data is published),
// and "adapter" names the base by its content digest (base_digest).
namespace sb::model {

constexpr int64_t kManifestFormatVersion = 4;  // the newest this build reads and writes
// Bases and adapters are written as version 4 (older readers refuse them); style models keep
// 2 or 3, so their bytes are what older builds wrote.
constexpr int64_t kManifestFormatVersionBaseAdapter = 4;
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

// How an adapter's starting style was chosen under DP (site_trainer/adapter_trainer.h
// choose_initial_style): one Gaussian mechanism on the units' votes (sensitivity 1), composed into
// the record's epsilon as a phase (q = 1, noise_multiplier, 1 release).
struct SelectionPrivacyRecord {
    std::string mechanism = "gaussian_votes";  // one vote per unit, Gaussian noise on the counts
    double noise_multiplier = 0;               // sigma of the counts' noise

    bool operator==(const SelectionPrivacyRecord&) const = default;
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
    // The statistics' release; absent: they are exact (bundles before it, or --dp-exact-stats),
    // or, for an adapter, its base's (public data: nothing of the site's is released).
    std::optional<StatisticsPrivacyRecord> statistics;
    // An adapter's choice of its starting style; absent: none made under DP.
    std::optional<SelectionPrivacyRecord> selection;

    bool operator==(const PrivacyRecord&) const = default;
};

Status validate(const PrivacyRecord& record);
// The phases of the mechanisms a record describes besides DP-SGD's steps (statistics, selection),
// as (q = 1, sigma, releases), for an accountant to compose with the steps.
std::vector<std::pair<double, int64_t>> release_phases(const PrivacyRecord& record);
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

enum class ModelKind { kStyle, kBase, kAdapter };
std::string_view model_kind_name(ModelKind kind);  // "style", "base", "adapter"

// Which base an adapter belongs to and how it was made. Names and digests only.
struct AdapterRecord {
    std::string kind;         // "embedding" or "film" (config.h AdapterKind)
    std::string base;         // the base's style field (its name)
    std::string base_sha256;  // base_digest(base manifest): 64 lower-case hex digits
    std::string init_style;   // the public style of the base the adapter started from

    bool operator==(const AdapterRecord&) const = default;
};

struct Manifest {
    int64_t format_version = kManifestFormatVersionWithoutAudit;
    ModelKind kind = ModelKind::kStyle;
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
    std::vector<std::string> base_styles;  // kind base: the public styles (table rows 1..S)
    std::optional<AdapterRecord> adapter;  // kind adapter

    bool operator==(const Manifest&) const = default;
};

// The identity of a base that adapters name: SHA-256 (hex) of its canonical manifest without
// what publishing adds (site, published_at, audit), so a base keeps its digest when published.
// It covers the weights (weights_sha256), architecture, layout, standardization and styles.
std::string base_digest(const Manifest& base);

// Empty when `adapter` (kind adapter) belongs to `base` (kind base): the record's name and
// digest are the base's, and the architecture, layout and standardization are the base's own;
// otherwise the first difference in words.
std::string describe_base_mismatch(const Manifest& adapter, const Manifest& base);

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
// The same against what the manifest's kind implies: the architecture's tensors for a style
// model or a base, the adapter's tensors (adapter_tensors) for an adapter.
Status check_weights(const bundle::SafetensorsHeader& weights, const Manifest& manifest);
// Name -> shape of the tensors a manifest's weights file holds.
std::map<std::string, std::vector<int64_t>> expected_weights(const Manifest& manifest);

}  // namespace sb::model
