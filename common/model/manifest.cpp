#include "common/model/manifest.h"

#include <cmath>
#include <set>

namespace sb::model {

namespace {

constexpr int64_t kMaxExactInteger = int64_t{1} << 53;  // JSON readers elsewhere use doubles
constexpr double kMaxLoss = 1e6;

Status invalid(const std::string& message) { return Status::invalid_argument("manifest: " + message); }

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
    return {};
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
    return o;
}

Result<PrivacyRecord> privacy_record_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("privacy must be an object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(
        json::only_keys(o,
                        {"unit", "mechanism", "accountant", "sample_rate", "noise_multiplier",
                         "clip_norm", "steps", "noise_draws", "epsilon", "delta"},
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
    SB_RETURN_IF_ERROR(validate(r));
    return r;
}

Status validate(const Manifest& m) {
    SB_RETURN_IF_ERROR(check_version(m.format_version));
    if (m.privacy) {
        if (m.format_version < 2) return invalid("privacy needs format_version 2");
        SB_RETURN_IF_ERROR(validate(*m.privacy));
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
                             "layout", "standardization", "training", "weights_sha256", "privacy"},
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

Status check_weights(const bundle::SafetensorsHeader& weights, const DenoiserConfig& architecture) {
    const auto expected = expected_tensors(architecture);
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

}  // namespace sb::model
