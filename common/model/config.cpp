#include "common/model/config.h"

namespace sb::model {

namespace {

Status out_of_range(std::string_view field, int64_t value, int64_t min, int64_t max) {
    return Status::invalid_argument("denoiser config: " + std::string(field) + " = " +
                                    std::to_string(value) + " is outside [" + std::to_string(min) +
                                    ", " + std::to_string(max) + "]");
}

Status check(std::string_view field, int64_t value, int64_t min, int64_t max) {
    return value < min || value > max ? out_of_range(field, value, min, max) : Status{};
}

void add_linear(std::map<std::string, std::vector<int64_t>>& t, const std::string& name, int64_t in,
                int64_t out) {
    t[name + ".weight"] = {out, in};
    t[name + ".bias"] = {out};
}

void add_norm(std::map<std::string, std::vector<int64_t>>& t, const std::string& name, int64_t d) {
    t[name + ".weight"] = {d};
    t[name + ".bias"] = {d};
}

}  // namespace

Status DenoiserConfig::validate() const {
    using L = DenoiserConfigLimits;
    SB_RETURN_IF_ERROR(check("feature_dim", feature_dim, 1, L::kMaxFeatureDim));
    SB_RETURN_IF_ERROR(check("condition_dim", condition_dim, 1, L::kMaxConditionDim));
    SB_RETURN_IF_ERROR(check("d_model", d_model, 8, L::kMaxDModel));
    SB_RETURN_IF_ERROR(check("ff_dim", ff_dim, 1, L::kMaxFfDim));
    SB_RETURN_IF_ERROR(check("layers", layers, 1, L::kMaxLayers));
    SB_RETURN_IF_ERROR(check("heads", heads, 1, L::kMaxHeads));
    SB_RETURN_IF_ERROR(check("cond_layers", cond_layers, 0, L::kMaxCondLayers));
    SB_RETURN_IF_ERROR(check("frames", frames, L::kMinFrames, L::kMaxFrames));
    SB_RETURN_IF_ERROR(check("styles", styles, 0, L::kMaxStyles));
    if (d_model % heads != 0 || (d_model / heads) % 2 != 0) {
        return Status::invalid_argument("denoiser config: d_model = " + std::to_string(d_model) +
                                        " must split into " + std::to_string(heads) +
                                        " heads of even width (rotary embeddings rotate pairs)");
    }
    if (!(dropout >= 0.0 && dropout < 1.0)) {
        return Status::invalid_argument("denoiser config: dropout = " + std::to_string(dropout) +
                                        " is outside [0, 1)");
    }
    int64_t params = parameter_count(*this);
    if (params > L::kMaxParameters) {
        return Status::invalid_argument("denoiser config: " + std::to_string(params) +
                                        " parameters exceed the limit of " +
                                        std::to_string(L::kMaxParameters));
    }
    return {};
}

std::vector<std::string> preset_names() { return {"tiny", "small", "paper"}; }

Result<DenoiserConfig> preset_config(std::string_view preset, int64_t feature_dim,
                                     int64_t condition_dim) {
    DenoiserConfig c;
    c.feature_dim = feature_dim;
    c.condition_dim = condition_dim;
    if (preset == "tiny") {
        c.d_model = 64, c.ff_dim = 256, c.layers = 2, c.heads = 4, c.cond_layers = 1, c.frames = 60;
    } else if (preset == "small") {
        c.d_model = 128, c.ff_dim = 512, c.layers = 4, c.heads = 4, c.cond_layers = 1,
        c.frames = 150;
    } else if (preset == "paper") {
        c.d_model = 512, c.ff_dim = 1024, c.layers = 8, c.heads = 8, c.cond_layers = 2,
        c.frames = 150;
    } else {
        return Status::invalid_argument("unknown preset '" + std::string(preset) +
                                        "' (use tiny, small or paper)");
    }
    SB_RETURN_IF_ERROR(c.validate());
    return c;
}

json::Value to_json(const DenoiserConfig& c) {
    json::Object o;
    o["feature_dim"] = c.feature_dim;
    o["condition_dim"] = c.condition_dim;
    o["d_model"] = c.d_model;
    o["ff_dim"] = c.ff_dim;
    o["layers"] = c.layers;
    o["heads"] = c.heads;
    o["cond_layers"] = c.cond_layers;
    o["frames"] = c.frames;
    o["dropout"] = c.dropout;
    if (c.styles > 0) o["styles"] = c.styles;
    return o;
}

Result<DenoiserConfig> denoiser_config_from_json(const json::Value& value) {
    if (!value.is_object()) {
        return Status::invalid_argument("denoiser config: expected an object, got " +
                                        std::string(json::type_name(value.type())));
    }
    const json::Object& o = value.as_object();
    auto prefixed = [](const Status& s) { return s.with_prefix("denoiser config"); };
    if (Status s = json::only_keys(o,
                                   {"feature_dim", "condition_dim", "d_model", "ff_dim", "layers",
                                    "heads", "cond_layers", "frames", "dropout", "styles"},
                                   "denoiser config");
        !s.ok()) {
        return s;
    }
    using L = DenoiserConfigLimits;
    DenoiserConfig c;
    struct IntField {
        const char* name;
        int64_t* target;
        int64_t min, max;
    };
    const IntField fields[] = {
        {"feature_dim", &c.feature_dim, 1, L::kMaxFeatureDim},
        {"condition_dim", &c.condition_dim, 1, L::kMaxConditionDim},
        {"d_model", &c.d_model, 8, L::kMaxDModel},
        {"ff_dim", &c.ff_dim, 1, L::kMaxFfDim},
        {"layers", &c.layers, 1, L::kMaxLayers},
        {"heads", &c.heads, 1, L::kMaxHeads},
        {"cond_layers", &c.cond_layers, 0, L::kMaxCondLayers},
        {"frames", &c.frames, L::kMinFrames, L::kMaxFrames},
    };
    for (const IntField& f : fields) {
        auto v = json::get_int(o, f.name, f.min, f.max);
        if (!v.ok()) return prefixed(v.status());
        *f.target = *v;
    }
    auto dropout = json::get_double(o, "dropout");
    if (!dropout.ok()) return prefixed(dropout.status());
    c.dropout = *dropout;
    if (o.count("styles")) {
        // Written only when above 0: an explicit 0 is not what this build writes.
        auto styles = json::get_int(o, "styles", 1, L::kMaxStyles);
        if (!styles.ok()) return prefixed(styles.status());
        c.styles = *styles;
    }
    SB_RETURN_IF_ERROR(c.validate());
    return c;
}

std::map<std::string, std::vector<int64_t>> expected_tensors(const DenoiserConfig& c) {
    const int64_t d = c.d_model;
    std::map<std::string, std::vector<int64_t>> t;
    auto add_attention = [&](const std::string& name, bool cross) {
        if (cross) {
            add_linear(t, name + ".q", d, d);
            add_linear(t, name + ".kv", d, 2 * d);
        } else {
            add_linear(t, name + ".qkv", d, 3 * d);
        }
        add_linear(t, name + ".out", d, d);
    };
    auto add_ff = [&](const std::string& name) {
        add_linear(t, name + ".linear1", d, c.ff_dim);
        add_linear(t, name + ".linear2", c.ff_dim, d);
    };

    add_linear(t, "input_projection", c.feature_dim, d);
    add_linear(t, "cond_projection", c.condition_dim, d);
    for (int64_t i = 0; i < c.cond_layers; ++i) {
        std::string p = "cond_encoder." + std::to_string(i);
        add_norm(t, p + ".norm1", d);
        add_attention(p + ".self_attn", false);
        add_norm(t, p + ".norm2", d);
        add_ff(p + ".ff");
    }
    t["null_cond_tokens"] = {1, c.frames, d};
    t["null_cond_hidden"] = {1, d};
    add_norm(t, "cond_summary.norm", d);
    add_linear(t, "cond_summary.linear1", d, d);
    add_linear(t, "cond_summary.linear2", d, d);
    add_linear(t, "time_mlp", d, 4 * d);
    add_linear(t, "time_film", 4 * d, d);
    add_linear(t, "time_tokens", 4 * d, 2 * d);
    add_norm(t, "memory_norm", d);
    for (int64_t i = 0; i < c.layers; ++i) {
        std::string p = "decoder." + std::to_string(i);
        add_norm(t, p + ".norm1", d);
        add_attention(p + ".self_attn", false);
        add_linear(t, p + ".film1", d, 2 * d);
        add_norm(t, p + ".norm2", d);
        add_attention(p + ".cross_attn", true);
        add_linear(t, p + ".film2", d, 2 * d);
        add_norm(t, p + ".norm3", d);
        add_ff(p + ".ff");
        add_linear(t, p + ".film3", d, 2 * d);
    }
    add_linear(t, "output_projection", d, c.feature_dim);
    if (c.styles > 0) t["style_embeddings"] = {c.styles + 1, d};
    return t;
}

namespace {

int64_t element_count(const std::map<std::string, std::vector<int64_t>>& tensors) {
    int64_t total = 0;
    for (const auto& [name, shape] : tensors) {
        int64_t n = 1;
        for (int64_t s : shape) n *= s;
        total += n;
    }
    return total;
}

}  // namespace

int64_t parameter_count(const DenoiserConfig& config) {
    return element_count(expected_tensors(config));
}

std::string_view adapter_kind_name(AdapterKind kind) {
    switch (kind) {
        case AdapterKind::kEmbedding:
            return "embedding";
        case AdapterKind::kFilm:
            return "film";
        case AdapterKind::kLowRank:
            return "lowrank";
    }
    return "embedding";
}

Result<AdapterKind> parse_adapter_kind(std::string_view name) {
    if (name == "embedding") return AdapterKind::kEmbedding;
    if (name == "film") return AdapterKind::kFilm;
    if (name == "lowrank") return AdapterKind::kLowRank;
    return Status::invalid_argument("unknown adapter kind '" + std::string(name) +
                                    "' (use embedding, film or lowrank)");
}

std::map<std::string, std::vector<int64_t>> adapter_tensors(const DenoiserConfig& c,
                                                            AdapterKind kind) {
    std::map<std::string, std::vector<int64_t>> t;
    t["style_embedding"] = {c.d_model};
    if (kind == AdapterKind::kFilm || kind == AdapterKind::kLowRank) {
        t["film_scale"] = {c.layers, 3, c.d_model};
        t["film_shift"] = {c.layers, 3, c.d_model};
    }
    if (kind == AdapterKind::kLowRank) {
        t["ff_down"] = {c.layers, kAdapterRank, c.ff_dim};
        t["ff_up"] = {c.layers, c.d_model, kAdapterRank};
        t["out_down"] = {kAdapterRank, c.d_model};
        t["out_up"] = {c.feature_dim, kAdapterRank};
    }
    return t;
}

int64_t adapter_parameter_count(const DenoiserConfig& config, AdapterKind kind) {
    return element_count(adapter_tensors(config, kind));
}

}  // namespace sb::model
