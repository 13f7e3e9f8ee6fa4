#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/json.h"
#include "common/util/status.h"

// The denoiser's architecture, torch-free: the coordinator checks received bundles against it
// and the fuzz build parses it.
namespace sb::model {

// Hyper-parameters of the EDGE-style denoiser (see denoiser.h). Every field is bounded by
// validate(), so a config read from a peer cannot ask for an absurd model.
struct DenoiserConfig {
    int64_t feature_dim = 0;    // F: motion features per frame (from the feature layout)
    int64_t condition_dim = 0;  // C: condition channels per frame (from the feature layout)
    int64_t d_model = 128;      // d: token width
    int64_t ff_dim = 512;       // hidden width of the feed-forward blocks
    int64_t layers = 4;         // decoder layers
    int64_t heads = 4;          // attention heads; d_model % heads == 0, head width even
    int64_t cond_layers = 1;    // encoder layers over the condition tokens
    int64_t frames = 150;       // clip length T the model is trained on (null condition length)
    double dropout = 0.1;       // dropout in attention and feed-forward outputs during training
    // Public styles of a base model's style table (pretrain): a learned d-vector per style, plus
    // row 0, the null style that style dropout trains, added to the FiLM input of every layer.
    // 0: a model of one style with no style input (train without --base).
    int64_t styles = 0;

    Status validate() const;
    bool operator==(const DenoiserConfig&) const = default;
};

// Bounds enforced by DenoiserConfig::validate().
struct DenoiserConfigLimits {
    static constexpr int64_t kMaxFeatureDim = 4096;
    static constexpr int64_t kMaxConditionDim = 1024;
    static constexpr int64_t kMaxDModel = 2048;
    static constexpr int64_t kMaxFfDim = 8192;
    static constexpr int64_t kMaxLayers = 32;
    static constexpr int64_t kMaxHeads = 64;
    static constexpr int64_t kMaxCondLayers = 8;
    static constexpr int64_t kMinFrames = 8;
    static constexpr int64_t kMaxFrames = 1024;
    static constexpr int64_t kMaxParameters = 200'000'000;
    static constexpr int64_t kMaxStyles = 256;
};

// Preset names: "tiny", "small", "paper" (the paper's size), with F and C from the data's layout.
std::vector<std::string> preset_names();
Result<DenoiserConfig> preset_config(std::string_view preset, int64_t feature_dim,
                                     int64_t condition_dim);

// JSON object with exactly the fields above ("styles" only when above 0
// "v", so the models before them read and write as before); from_json refuses unknown or missing
// fields, wrong types and out-of-range values.
json::Value to_json(const DenoiserConfig& config);
Result<DenoiserConfig> denoiser_config_from_json(const json::Value& value);

// Name -> shape of every parameter the denoiser built from `config` holds, without building it.
// The names are those of Denoiser::named_parameters() and of the weights file. With styles > 0
// also "style_embeddings": [styles + 1, d] (row 0 the null style).
std::map<std::string, std::vector<int64_t>> expected_tensors(const DenoiserConfig& config);
// Number of scalar parameters (the sum of the products of expected_tensors' shapes).
int64_t parameter_count(const DenoiserConfig& config);

// What a site adapter of a style-conditioned base trains (the base's weights stay frozen):
//   kEmbedding: its own style vector, "style_embedding" [d];
//   kFilm:      that plus offsets of every decoder layer's FiLM vectors, "film_scale" and
//               "film_shift" [layers, 3, d] (self-attention, cross-attention, feed-forward);
//   kLowRank:   kFilm's tensors plus rank-kAdapterRank updates (LoRA: W + up * down) of every
//               decoder layer's feed-forward output, "ff_down" [layers, r, ff_dim] and "ff_up"
//               [layers, d, r], and of the output projection, "out_down" [r, d] and "out_up"
//               [F, r]: what the FiLM offsets cannot reach, the map from features to motion.
enum class AdapterKind { kEmbedding, kFilm, kLowRank };
inline constexpr int64_t kAdapterRank = 4;             // r of a kLowRank adapter
std::string_view adapter_kind_name(AdapterKind kind);  // "embedding", "film", "lowrank"
Result<AdapterKind> parse_adapter_kind(std::string_view name);
// Name -> shape of an adapter's tensors for a base of `config` (config.styles > 0).
std::map<std::string, std::vector<int64_t>> adapter_tensors(const DenoiserConfig& config,
                                                            AdapterKind kind);
int64_t adapter_parameter_count(const DenoiserConfig& config, AdapterKind kind);

}  // namespace sb::model
