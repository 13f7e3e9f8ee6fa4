#include "common/model/manifest.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "common/util/digest.h"

namespace sb::model {

namespace {

constexpr int64_t kMaxExactInteger = int64_t{1} << 53;  // JSON readers elsewhere use doubles
constexpr double kMaxLoss = 1e6;

Status invalid(const std::string& message) {
    return Status::invalid_argument("manifest: " + message);
}

bool is_hex_digest(std::string_view s) {
    if (s.size() != 64) return false;
    for (char c : s) {
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    }
    return true;
}

Status check_values(const std::vector<float>& values, size_t expected, bool positive,
                    const std::string& what) {
    if (values.size() != expected) {
        return invalid("standardization " + what + " has " + std::to_string(values.size()) +
                       " values, the layout needs " + std::to_string(expected));
    }
    for (size_t i = 0; i < values.size(); ++i) {
        if (!std::isfinite(values[i]) || (positive && !(values[i] > 0))) {
            return invalid("standardization " + what + "[" + std::to_string(i) + "] must be " +
                           (positive ? "a positive finite number" : "finite"));
        }
    }
    return {};
}

Status check_loss(double loss, const std::string& what) {
    if (!std::isfinite(loss) || loss < 0 || loss > kMaxLoss) {
        return invalid("training." + what + " must be a finite number in [0, 1e6]");
    }
    return {};
}

json::Value summary_to_json(const TrainingSummary& t) {
    json::Object o;
    o["preset"] = t.preset;
    o["steps"] = t.steps;
    o["batch"] = t.batch;
    o["seed"] = t.seed;
    o["clips"] = t.clips;
    o["first_loss"] = t.first_loss;
    o["final_loss"] = t.final_loss;
    return o;
}

Result<TrainingSummary> summary_from_json(const json::Object& o) {
    SB_RETURN_IF_ERROR(json::only_keys(
        o, {"preset", "steps", "batch", "seed", "clips", "first_loss", "final_loss"}, "training"));
    TrainingSummary t;
    SB_ASSIGN_OR_RETURN(t.preset, json::get_string(o, "preset", 16));
    SB_ASSIGN_OR_RETURN(t.steps, json::get_int(o, "steps", 0, 1'000'000'000));
    SB_ASSIGN_OR_RETURN(t.batch, json::get_int(o, "batch", 1, 4096));
    SB_ASSIGN_OR_RETURN(t.seed, json::get_int(o, "seed", 0, kMaxExactInteger));
    SB_ASSIGN_OR_RETURN(t.clips, json::get_int(o, "clips", 1, 1'000'000'000));
    SB_ASSIGN_OR_RETURN(t.first_loss, json::get_double(o, "first_loss"));
    SB_ASSIGN_OR_RETURN(t.final_loss, json::get_double(o, "final_loss"));
    return t;
}

Status check_version(int64_t version) {
    if (version < kOldestManifestFormatVersion || version > kManifestFormatVersion) {
        return invalid("format_version " + std::to_string(version) +
                       " is not supported (this build reads versions " +
                       std::to_string(kOldestManifestFormatVersion) + " to " +
                       std::to_string(kManifestFormatVersion) + ")");
    }
    return {};
}

std::string shape_text(const std::vector<int64_t>& shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

}  // namespace

Status validate(const PrivacyRecord& r) {
    auto bad = [](const std::string& what) { return invalid("privacy." + what); };
    if (r.unit != "file" && r.unit != "clip") return bad("unit must be file or clip");
    if (r.mechanism != "sampled_gaussian") return bad("mechanism must be sampled_gaussian");
    if (r.accountant != "rdp") return bad("accountant must be rdp");
    if (!(r.sample_rate > 0 && r.sample_rate <= 1)) return bad("sample_rate must be in (0, 1]");
    if (!(r.noise_multiplier > 0 && r.noise_multiplier <= 1e4)) {
        return bad("noise_multiplier must be in (0, 1e4]");
    }
    if (!(r.clip_norm > 0 && r.clip_norm <= 1e6)) return bad("clip_norm must be in (0, 1e6]");
    if (r.steps < 0 || r.steps > 1'000'000'000) return bad("steps out of range");
    if (r.noise_draws < 1 || r.noise_draws > 64) return bad("noise_draws must be in [1, 64]");
    if (!(r.epsilon >= 0 && r.epsilon <= 1e6)) return bad("epsilon must be a number in [0, 1e6]");
    if (!(r.delta > 0 && r.delta < 1)) return bad("delta must be in (0, 1)");
    if (r.statistics) {
        const StatisticsPrivacyRecord& st = *r.statistics;
        if (st.mechanism != "gaussian") return bad("statistics.mechanism must be gaussian");
        if (!(st.noise_multiplier > 0 && st.noise_multiplier <= 1e4)) {
            return bad("statistics.noise_multiplier must be in (0, 1e4]");
        }
        if (st.releases != 2) return bad("statistics.releases must be 2");
        if (!(st.mean_clip > 0 && st.mean_clip <= 1e3) ||
            !(st.spread_clip > 0 && st.spread_clip <= 1e3)) {
            return bad("statistics clip norms must be in (0, 1e3]");
        }
    }
    if (r.selection) {
        if (r.selection->mechanism != "gaussian_votes") {
            return bad("selection.mechanism must be gaussian_votes");
        }
        if (!(r.selection->noise_multiplier > 0 && r.selection->noise_multiplier <= 1e4)) {
            return bad("selection.noise_multiplier must be in (0, 1e4]");
        }
    }
    return {};
}

std::vector<std::pair<double, int64_t>> release_phases(const PrivacyRecord& r) {
    std::vector<std::pair<double, int64_t>> phases;
    if (r.statistics) phases.emplace_back(r.statistics->noise_multiplier, r.statistics->releases);
    if (r.selection) phases.emplace_back(r.selection->noise_multiplier, 1);
    return phases;
}

json::Value to_json(const PrivacyRecord& r) {
    json::Object o;
    o["unit"] = r.unit;
    o["mechanism"] = r.mechanism;
    o["accountant"] = r.accountant;
    o["sample_rate"] = r.sample_rate;
    o["noise_multiplier"] = r.noise_multiplier;
    o["clip_norm"] = r.clip_norm;
    o["steps"] = r.steps;
    o["noise_draws"] = r.noise_draws;
    o["epsilon"] = r.epsilon;
    o["delta"] = r.delta;
    if (r.statistics) {
        json::Object st;
        st["mechanism"] = r.statistics->mechanism;
        st["noise_multiplier"] = r.statistics->noise_multiplier;
        st["releases"] = r.statistics->releases;
        st["mean_clip"] = r.statistics->mean_clip;
        st["spread_clip"] = r.statistics->spread_clip;
        o["statistics"] = st;
    }
    if (r.selection) {
        json::Object sel;
        sel["mechanism"] = r.selection->mechanism;
        sel["noise_multiplier"] = r.selection->noise_multiplier;
        o["selection"] = sel;
    }
    return o;
}

Result<PrivacyRecord> privacy_record_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("privacy must be an object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o,
        {"unit", "mechanism", "accountant", "sample_rate", "noise_multiplier", "clip_norm", "steps",
         "noise_draws", "epsilon", "delta", "statistics", "selection"},
        "privacy"));
    PrivacyRecord r;
    SB_ASSIGN_OR_RETURN(r.unit, json::get_string(o, "unit", 16));
    SB_ASSIGN_OR_RETURN(r.mechanism, json::get_string(o, "mechanism", 32));
    SB_ASSIGN_OR_RETURN(r.accountant, json::get_string(o, "accountant", 16));
    SB_ASSIGN_OR_RETURN(r.sample_rate, json::get_double(o, "sample_rate"));
    SB_ASSIGN_OR_RETURN(r.noise_multiplier, json::get_double(o, "noise_multiplier"));
    SB_ASSIGN_OR_RETURN(r.clip_norm, json::get_double(o, "clip_norm"));
    SB_ASSIGN_OR_RETURN(r.steps, json::get_int(o, "steps", 0, 1'000'000'000));
    SB_ASSIGN_OR_RETURN(r.noise_draws, json::get_int(o, "noise_draws", 1, 64));
    SB_ASSIGN_OR_RETURN(r.epsilon, json::get_double(o, "epsilon"));
    SB_ASSIGN_OR_RETURN(r.delta, json::get_double(o, "delta"));
    if (o.count("statistics")) {
        const json::Value& v = o.at("statistics");
        if (!v.is_object()) return invalid("privacy.statistics must be an object");
        const json::Object& so = v.as_object();
        SB_RETURN_IF_ERROR(json::only_keys(
            so, {"mechanism", "noise_multiplier", "releases", "mean_clip", "spread_clip"},
            "privacy.statistics"));
        StatisticsPrivacyRecord st;
        SB_ASSIGN_OR_RETURN(st.mechanism, json::get_string(so, "mechanism", 32));
        SB_ASSIGN_OR_RETURN(st.noise_multiplier, json::get_double(so, "noise_multiplier"));
        SB_ASSIGN_OR_RETURN(st.releases, json::get_int(so, "releases", 0, 64));
        SB_ASSIGN_OR_RETURN(st.mean_clip, json::get_double(so, "mean_clip"));
        SB_ASSIGN_OR_RETURN(st.spread_clip, json::get_double(so, "spread_clip"));
        r.statistics = st;
    }
    if (o.count("selection")) {
        const json::Value& v = o.at("selection");
        if (!v.is_object()) return invalid("privacy.selection must be an object");
        const json::Object& so = v.as_object();
        SB_RETURN_IF_ERROR(
            json::only_keys(so, {"mechanism", "noise_multiplier"}, "privacy.selection"));
        SelectionPrivacyRecord sel;
        SB_ASSIGN_OR_RETURN(sel.mechanism, json::get_string(so, "mechanism", 32));
        SB_ASSIGN_OR_RETURN(sel.noise_multiplier, json::get_double(so, "noise_multiplier"));
        r.selection = sel;
    }
    SB_RETURN_IF_ERROR(validate(r));
    return r;
}

std::string audit_verdict(const AuditRecord& r) {
    const bool flagged_ok = static_cast<double>(r.nn_flagged) <=
                            r.max_flagged_share * static_cast<double>(r.samples) + 1e-9;
    return r.auc <= r.max_auc && r.tpr <= r.max_tpr && flagged_ok ? "pass" : "fail";
}

Status validate(const AuditRecord& r) {
    auto bad = [](const std::string& what) { return invalid("audit." + what); };
    if (r.verdict != "pass" && r.verdict != "fail") return bad("verdict must be pass or fail");
    if (!is_hex_digest(r.weights_sha256)) {
        return bad("weights_sha256 must be 64 lower-case hex digits");
    }
    if (r.seed < 0 || r.seed > kMaxExactInteger) return bad("seed out of range");
    constexpr int64_t kMaxCount = 1'000'000'000;
    for (auto [count, name] : {std::pair{r.samples, "samples"},
                               {r.training_clips, "training_clips"},
                               {r.training_files, "training_files"},
                               {r.holdout_clips, "holdout_clips"},
                               {r.holdout_files, "holdout_files"}}) {
        if (count < 1 || count > kMaxCount) return bad(std::string(name) + " out of range");
    }
    if (r.nn_flagged < 0 || r.nn_flagged > r.samples)
        return bad("nn_flagged must be in [0, samples]");
    for (auto [value, name] : {std::pair{r.auc, "auc"},
                               {r.auc_low, "auc_low"},
                               {r.auc_high, "auc_high"},
                               {r.fpr, "fpr"},
                               {r.tpr, "tpr"},
                               {r.tpr_low, "tpr_low"},
                               {r.tpr_high, "tpr_high"},
                               {r.max_auc, "max_auc"},
                               {r.max_tpr, "max_tpr"},
                               {r.max_flagged_share, "max_flagged_share"}}) {
        if (!(value >= 0 && value <= 1)) return bad(std::string(name) + " must be in [0, 1]");
    }
    if (r.auc_low > r.auc_high || r.tpr_low > r.tpr_high) {
        return bad("interval bounds are reversed");
    }
    for (auto [value, name] : {std::pair{r.median_training_cm, "median_training_cm"},
                               {r.median_holdout_cm, "median_holdout_cm"},
                               {r.nn_threshold, "nn_threshold"}}) {
        if (!(value >= 0 && value <= 1e6)) return bad(std::string(name) + " must be in [0, 1e6]");
    }
    if (r.verdict != audit_verdict(r)) {
        return bad("verdict '" + r.verdict + "' contradicts its own numbers and thresholds");
    }
    return {};
}

json::Value to_json(const AuditRecord& r) {
    json::Object o;
    o["verdict"] = r.verdict;
    o["weights_sha256"] = r.weights_sha256;
    o["seed"] = r.seed;
    o["samples"] = r.samples;
    o["training_clips"] = r.training_clips;
    o["training_files"] = r.training_files;
    o["holdout_clips"] = r.holdout_clips;
    o["holdout_files"] = r.holdout_files;
    o["median_training_cm"] = r.median_training_cm;
    o["median_holdout_cm"] = r.median_holdout_cm;
    o["nn_threshold"] = r.nn_threshold;
    o["nn_flagged"] = r.nn_flagged;
    o["auc"] = r.auc;
    o["auc_low"] = r.auc_low;
    o["auc_high"] = r.auc_high;
    o["fpr"] = r.fpr;
    o["tpr"] = r.tpr;
    o["tpr_low"] = r.tpr_low;
    o["tpr_high"] = r.tpr_high;
    o["max_auc"] = r.max_auc;
    o["max_tpr"] = r.max_tpr;
    o["max_flagged_share"] = r.max_flagged_share;
    return o;
}

Result<AuditRecord> audit_record_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("audit must be an object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(o,
                                       {"verdict",
                                        "weights_sha256",
                                        "seed",
                                        "samples",
                                        "training_clips",
                                        "training_files",
                                        "holdout_clips",
                                        "holdout_files",
                                        "median_training_cm",
                                        "median_holdout_cm",
                                        "nn_threshold",
                                        "nn_flagged",
                                        "auc",
                                        "auc_low",
                                        "auc_high",
                                        "fpr",
                                        "tpr",
                                        "tpr_low",
                                        "tpr_high",
                                        "max_auc",
                                        "max_tpr",
                                        "max_flagged_share"},
                                       "audit"));
    AuditRecord r;
    SB_ASSIGN_OR_RETURN(r.verdict, json::get_string(o, "verdict", 8));
    SB_ASSIGN_OR_RETURN(r.weights_sha256, json::get_string(o, "weights_sha256", 64));
    SB_ASSIGN_OR_RETURN(r.seed, json::get_int(o, "seed", 0, kMaxExactInteger));
    constexpr int64_t kMaxCount = 1'000'000'000;
    SB_ASSIGN_OR_RETURN(r.samples, json::get_int(o, "samples", 1, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.training_clips, json::get_int(o, "training_clips", 1, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.training_files, json::get_int(o, "training_files", 1, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.holdout_clips, json::get_int(o, "holdout_clips", 1, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.holdout_files, json::get_int(o, "holdout_files", 1, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.median_training_cm, json::get_double(o, "median_training_cm"));
    SB_ASSIGN_OR_RETURN(r.median_holdout_cm, json::get_double(o, "median_holdout_cm"));
    SB_ASSIGN_OR_RETURN(r.nn_threshold, json::get_double(o, "nn_threshold"));
    SB_ASSIGN_OR_RETURN(r.nn_flagged, json::get_int(o, "nn_flagged", 0, kMaxCount));
    SB_ASSIGN_OR_RETURN(r.auc, json::get_double(o, "auc"));
    SB_ASSIGN_OR_RETURN(r.auc_low, json::get_double(o, "auc_low"));
    SB_ASSIGN_OR_RETURN(r.auc_high, json::get_double(o, "auc_high"));
    SB_ASSIGN_OR_RETURN(r.fpr, json::get_double(o, "fpr"));
    SB_ASSIGN_OR_RETURN(r.tpr, json::get_double(o, "tpr"));
    SB_ASSIGN_OR_RETURN(r.tpr_low, json::get_double(o, "tpr_low"));
    SB_ASSIGN_OR_RETURN(r.tpr_high, json::get_double(o, "tpr_high"));
    SB_ASSIGN_OR_RETURN(r.max_auc, json::get_double(o, "max_auc"));
    SB_ASSIGN_OR_RETURN(r.max_tpr, json::get_double(o, "max_tpr"));
    SB_ASSIGN_OR_RETURN(r.max_flagged_share, json::get_double(o, "max_flagged_share"));
    SB_RETURN_IF_ERROR(validate(r));
    return r;
}

std::string_view model_kind_name(ModelKind kind) {
    switch (kind) {
        case ModelKind::kBase:
            return "base";
        case ModelKind::kAdapter:
            return "adapter";
        case ModelKind::kStyle:
            break;
    }
    return "style";
}

namespace {

Status validate_kind(const Manifest& m) {
    if (m.kind != ModelKind::kStyle && m.format_version < kManifestFormatVersionBaseAdapter) {
        return invalid("a " + std::string(model_kind_name(m.kind)) + " needs format_version " +
                       std::to_string(kManifestFormatVersionBaseAdapter));
    }
    if (m.kind != ModelKind::kBase && !m.base_styles.empty()) {
        return invalid("styles belongs to a base only");
    }
    if (m.kind != ModelKind::kAdapter && m.adapter) {
        return invalid("adapter belongs to an adapter only");
    }
    switch (m.kind) {
        case ModelKind::kStyle:
            if (m.architecture.styles != 0) {
                return invalid("architecture.styles belongs to a base or an adapter");
            }
            return {};
        case ModelKind::kBase: {
            if (m.base_styles.empty() ||
                static_cast<int64_t>(m.base_styles.size()) != m.architecture.styles) {
                return invalid("a base lists " + std::to_string(m.base_styles.size()) +
                               " styles but its architecture has " +
                               std::to_string(m.architecture.styles));
            }
            std::set<std::string> seen;
            for (const std::string& name : m.base_styles) {
                SB_RETURN_IF_ERROR(check_name(name, "base style").with_prefix("manifest"));
                if (!seen.insert(name).second) return invalid("base style '" + name + "' twice");
            }
            if (m.privacy) return invalid("a base is trained on public data: no privacy record");
            return {};
        }
        case ModelKind::kAdapter: {
            if (!m.adapter) return invalid("an adapter needs its adapter record");
            if (m.architecture.styles < 1) {
                return invalid("an adapter's architecture is its base's: styles must be >= 1");
            }
            const AdapterRecord& a = *m.adapter;
            SB_RETURN_IF_ERROR(parse_adapter_kind(a.kind).status().with_prefix("manifest adapter"));
            SB_RETURN_IF_ERROR(check_name(a.base, "adapter.base").with_prefix("manifest"));
            SB_RETURN_IF_ERROR(
                check_name(a.init_style, "adapter.init_style").with_prefix("manifest"));
            if (!is_hex_digest(a.base_sha256)) {
                return invalid("adapter.base_sha256 must be 64 lower-case hex digits");
            }
            return {};
        }
    }
    return {};
}

json::Value adapter_to_json(const AdapterRecord& a) {
    json::Object o;
    o["kind"] = a.kind;
    o["base"] = a.base;
    o["base_sha256"] = a.base_sha256;
    o["init_style"] = a.init_style;
    return o;
}

Result<AdapterRecord> adapter_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("adapter must be an object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(
        json::only_keys(o, {"kind", "base", "base_sha256", "init_style"}, "manifest adapter"));
    AdapterRecord a;
    SB_ASSIGN_OR_RETURN(a.kind, json::get_string(o, "kind", 16));
    SB_ASSIGN_OR_RETURN(a.base, json::get_string(o, "base", 64));
    SB_ASSIGN_OR_RETURN(a.base_sha256, json::get_string(o, "base_sha256", 64));
    SB_ASSIGN_OR_RETURN(a.init_style, json::get_string(o, "init_style", 64));
    return a;
}

}  // namespace

std::string base_digest(const Manifest& base) {
    Manifest content = base;
    content.site.reset();
    content.published_at.reset();
    content.audit.reset();
    return util::sha256_hex(serialize_manifest(content));
}

std::string describe_base_mismatch(const Manifest& adapter, const Manifest& base) {
    if (adapter.kind != ModelKind::kAdapter || !adapter.adapter) {
        return "'" + adapter.style + "' is not an adapter";
    }
    if (base.kind != ModelKind::kBase) return "'" + base.style + "' is not a base";
    const AdapterRecord& a = *adapter.adapter;
    if (a.base != base.style) {
        return "adapter '" + adapter.style + "' belongs to base '" + a.base + "', not '" +
               base.style + "'";
    }
    if (a.base_sha256 != base_digest(base)) {
        return "adapter '" + adapter.style + "' was trained on base '" + a.base + "' " +
               a.base_sha256.substr(0, 12) + ", this base '" + base.style + "' is " +
               base_digest(base).substr(0, 12);
    }
    if (!(adapter.architecture == base.architecture)) {
        return "adapter '" + adapter.style + "' declares another architecture than its base";
    }
    if (!(adapter.layout == base.layout)) {
        return "adapter '" + adapter.style + "' declares another feature layout than its base";
    }
    if (!(adapter.standardization == base.standardization)) {
        return "adapter '" + adapter.style +
               "' declares other standardization statistics than its base's";
    }
    if (std::find(base.base_styles.begin(), base.base_styles.end(), a.init_style) ==
        base.base_styles.end()) {
        return "adapter '" + adapter.style + "' starts from style '" + a.init_style +
               "', which base '" + base.style + "' does not have";
    }
    return {};
}

Status validate(const Manifest& m) {
    SB_RETURN_IF_ERROR(check_version(m.format_version));
    SB_RETURN_IF_ERROR(validate_kind(m));
    if (m.privacy) {
        if (m.format_version < 2) return invalid("privacy needs format_version 2");
        SB_RETURN_IF_ERROR(validate(*m.privacy));
    }
    if (m.audit) {
        if (m.format_version < 3) return invalid("audit needs format_version 3");
        SB_RETURN_IF_ERROR(validate(*m.audit));
        if (m.audit->weights_sha256 != m.weights_sha256) {
            return invalid(
                "audit.weights_sha256 is not the manifest's weights_sha256: the audit "
                "is of other weights (run site_trainer audit on this model)");
        }
    }
    SB_RETURN_IF_ERROR(check_name(m.style, "style name"));
    if (m.site) SB_RETURN_IF_ERROR(check_name(*m.site, "site name"));
    if (m.published_at && (*m.published_at < 0 || *m.published_at > kMaxExactInteger)) {
        return invalid("published_at must be a time in milliseconds since 1970 (0..2^53)");
    }
    SB_RETURN_IF_ERROR(m.architecture.validate().with_prefix("manifest architecture"));
    const auto features = static_cast<size_t>(m.layout.feature_dim());
    const auto conditions = static_cast<size_t>(m.layout.condition_dim());
    if (static_cast<int64_t>(features) != m.architecture.feature_dim ||
        static_cast<int64_t>(conditions) != m.architecture.condition_dim) {
        return invalid("architecture takes F = " + std::to_string(m.architecture.feature_dim) +
                       ", C = " + std::to_string(m.architecture.condition_dim) +
                       " but the layout has F = " + std::to_string(features) +
                       ", C = " + std::to_string(conditions));
    }
    const motion::Standardization& s = m.standardization;
    SB_RETURN_IF_ERROR(check_values(s.feature_mean, features, false, "feature_mean"));
    SB_RETURN_IF_ERROR(check_values(s.feature_std, features, true, "feature_std"));
    SB_RETURN_IF_ERROR(check_values(s.condition_mean, conditions, false, "condition_mean"));
    SB_RETURN_IF_ERROR(check_values(s.condition_std, conditions, true, "condition_std"));

    const TrainingSummary& t = m.training;
    static const std::set<std::string> kPresets = {"tiny", "small", "paper", "custom"};
    if (!kPresets.count(t.preset)) {
        return invalid("training.preset must be tiny, small, paper or custom");
    }
    if (t.steps < 0 || t.steps > 1'000'000'000 || t.batch < 1 || t.batch > 4096 || t.seed < 0 ||
        t.seed > kMaxExactInteger || t.clips < 1 || t.clips > 1'000'000'000) {
        return invalid("training steps, batch, seed or clips out of range");
    }
    SB_RETURN_IF_ERROR(check_loss(t.first_loss, "first_loss"));
    SB_RETURN_IF_ERROR(check_loss(t.final_loss, "final_loss"));
    if (!is_hex_digest(m.weights_sha256)) {
        return invalid("weights_sha256 must be 64 lower-case hex digits");
    }
    return {};
}

json::Value to_json(const Manifest& m) {
    json::Object o;
    o["format_version"] = m.format_version;
    o["style"] = m.style;
    if (m.site) o["site"] = *m.site;
    if (m.published_at) o["published_at"] = *m.published_at;
    o["architecture"] = to_json(m.architecture);
    o["layout"] = m.layout.to_json();
    o["standardization"] = m.standardization.to_json();
    o["training"] = summary_to_json(m.training);
    o["weights_sha256"] = m.weights_sha256;
    if (m.privacy) o["privacy"] = to_json(*m.privacy);
    if (m.audit) o["audit"] = to_json(*m.audit);
    if (m.kind != ModelKind::kStyle) o["kind"] = std::string(model_kind_name(m.kind));
    if (m.kind == ModelKind::kBase) {
        json::Array styles;
        for (const std::string& name : m.base_styles) styles.emplace_back(name);
        o["styles"] = styles;
    }
    if (m.adapter) o["adapter"] = adapter_to_json(*m.adapter);
    return o;
}

std::string serialize_manifest(const Manifest& manifest) {
    return json::dump_pretty(to_json(manifest));
}

Result<Manifest> manifest_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("expected a JSON object");
    const json::Object& o = value.as_object();
    auto fail = [](const Status& s) { return s.with_prefix("manifest"); };
    if (Status s =
            json::only_keys(o,
                            {"format_version", "style", "site", "published_at", "architecture",
                             "layout", "standardization", "training", "weights_sha256", "privacy",
                             "audit", "kind", "styles", "adapter"},
                            "manifest");
        !s.ok()) {
        return s;
    }
    Manifest m;
    auto version = json::get_int(o, "format_version", 0, 1'000'000);
    if (!version.ok()) return fail(version.status());
    m.format_version = *version;
    SB_RETURN_IF_ERROR(check_version(m.format_version));
    auto style = json::get_string(o, "style", 64);
    if (!style.ok()) return fail(style.status());
    m.style = *style;
    if (o.count("site")) {
        auto site = json::get_string(o, "site", 64);
        if (!site.ok()) return fail(site.status());
        m.site = *site;
    }
    if (o.count("published_at")) {
        auto published = json::get_int(o, "published_at", 0, kMaxExactInteger);
        if (!published.ok()) return fail(published.status());
        m.published_at = *published;
    }
    auto architecture = json::member(o, "architecture");
    if (!architecture.ok()) return fail(architecture.status());
    auto config = denoiser_config_from_json(**architecture);
    if (!config.ok()) return fail(config.status());
    m.architecture = *config;

    auto layout_json = json::member(o, "layout");
    if (!layout_json.ok()) return fail(layout_json.status());
    auto layout = motion::FeatureLayout::from_json(**layout_json);
    if (!layout.ok()) return layout.status().with_prefix("manifest layout");
    m.layout = std::move(*layout);

    auto standardization_json = json::member(o, "standardization");
    if (!standardization_json.ok()) return fail(standardization_json.status());
    auto standardization = motion::Standardization::from_json(**standardization_json);
    if (!standardization.ok()) return standardization.status().with_prefix("manifest");
    m.standardization = std::move(*standardization);

    auto training = json::get_object(o, "training");
    if (!training.ok()) return fail(training.status());
    auto summary = summary_from_json(**training);
    if (!summary.ok()) return fail(summary.status());
    m.training = *summary;

    auto digest = json::get_string(o, "weights_sha256", 64);
    if (!digest.ok()) return fail(digest.status());
    m.weights_sha256 = *digest;

    if (o.count("privacy")) {
        auto record = privacy_record_from_json(o.at("privacy"));
        if (!record.ok()) return record.status();
        m.privacy = std::move(*record);
    }
    if (o.count("audit")) {
        auto record = audit_record_from_json(o.at("audit"));
        if (!record.ok()) return record.status();
        m.audit = std::move(*record);
    }
    if (o.count("kind")) {
        auto kind = json::get_string(o, "kind", 16);
        if (!kind.ok()) return fail(kind.status());
        if (*kind == "base") {
            m.kind = ModelKind::kBase;
        } else if (*kind == "adapter") {
            m.kind = ModelKind::kAdapter;
        } else {
            return invalid("kind must be base or adapter (absent for a style model)");
        }
    }
    if (o.count("styles")) {
        auto styles = json::get_array(o, "styles", DenoiserConfigLimits::kMaxStyles);
        if (!styles.ok()) return fail(styles.status());
        for (const json::Value& v : **styles) {
            if (!v.is_string() || v.as_string().size() > 64) {
                return invalid("styles must be an array of style names");
            }
            m.base_styles.push_back(v.as_string());
        }
    }
    if (o.count("adapter")) {
        auto record = adapter_from_json(o.at("adapter"));
        if (!record.ok()) return record.status();
        m.adapter = std::move(*record);
    }
    SB_RETURN_IF_ERROR(validate(m));
    return m;
}

Result<Manifest> parse_manifest(std::string_view bytes) {
    json::ParseOptions options;
    options.max_bytes = kMaxManifestBytes;
    options.max_depth = 8;
    options.max_members = 100'000;
    auto document = json::parse(bytes, options);
    if (!document.ok()) return document.status().with_prefix("manifest.json");
    return manifest_from_json(*document);
}

namespace {

Status check_weights_against(const bundle::SafetensorsHeader& weights,
                             const std::map<std::string, std::vector<int64_t>>& expected) {
    for (const bundle::TensorInfo& t : weights.tensors) {
        auto it = expected.find(t.name);
        if (it == expected.end()) {
            return Status::invalid_argument("weights: unexpected tensor '" + t.name +
                                            "' (not part of the manifest's architecture)");
        }
        if (t.dtype != bundle::DType::kF32) {
            return Status::invalid_argument("weights: tensor '" + t.name + "' is " +
                                            std::string(bundle::dtype_name(t.dtype)) +
                                            ", expected F32");
        }
        if (t.shape != it->second) {
            return Status::invalid_argument("weights: tensor '" + t.name + "' has shape " +
                                            shape_text(t.shape) + ", the architecture needs " +
                                            shape_text(it->second));
        }
    }
    for (const auto& [name, shape] : expected) {
        if (weights.find(name) == nullptr) {
            return Status::invalid_argument("weights: missing tensor '" + name + "' of shape " +
                                            shape_text(shape));
        }
    }
    return {};
}

}  // namespace

std::map<std::string, std::vector<int64_t>> expected_weights(const Manifest& manifest) {
    if (manifest.kind == ModelKind::kAdapter && manifest.adapter) {
        auto kind = parse_adapter_kind(manifest.adapter->kind);
        if (kind.ok()) return adapter_tensors(manifest.architecture, *kind);
    }
    return expected_tensors(manifest.architecture);
}

Status check_weights(const bundle::SafetensorsHeader& weights, const DenoiserConfig& architecture) {
    return check_weights_against(weights, expected_tensors(architecture));
}

Status check_weights(const bundle::SafetensorsHeader& weights, const Manifest& manifest) {
    return check_weights_against(weights, expected_weights(manifest));
}

}  // namespace sb::model
