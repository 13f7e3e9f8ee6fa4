#pragma once

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

#include <cstdint>
#include <vector>

#include "common/model/config.h"

// The per-style denoiser: an x0-predicting transformer decoder after EDGE's DanceDecoder.
//
// Ref: Tseng, Castellon, Liu, "EDGE: Editable Dance Generation From Music" (CVPR 2023),
// github.com/Stanford-TML/EDGE model/model.py (DanceDecoder, FiLMTransformerDecoderLayer).
// Differences from that code, on purpose:
//   - rotary embeddings rotate the projected queries and keys (EDGE rotates the layer input
//     before the projections), so attention scores depend only on position differences;
//   - dropout acts on sublayer outputs and the feed-forward hidden layer, not on attention
//     weights, and draws bytes (attention.h: p to 1/256);
//   - attention is one GEMM per (batch, head) with its own backward (attention.h), the query
//     scale folded into the rotation.
//
// Vocabulary: B batch, T frames, F motion features, C condition channels, d = config.d_model,
// h heads, hd = d / h.
namespace sb::model {

// Interleaved rotary position embedding over a width W: pair (2i, 2i+1) at position p turns by
// p * base^(-2i / W). Holds precomputed cos/sin tables for positions [0, max_positions), and
// the same tables times query_scale, so rotating queries costs no per-call table products.
class RotaryEmbedding {
public:
    RotaryEmbedding() = default;
    RotaryEmbedding(int64_t width, int64_t max_positions, double base = 10000.0,
                    double query_scale = 1.0);

    // x: [B, T, W] or [B, T, N, W] float32 (N vectors per position, e.g. q and k), positions
    // offset .. offset + T - 1; scale multiplies the result (folds the attention scale in).
    at::Tensor rotate(const at::Tensor& x, int64_t offset, double scale = 1.0) const;
    // qk: [B, T, 2, W] (queries, then keys; the last dim contiguous) at positions 0 .. T-1 ->
    // [B, T, 2, W] contiguous: queries rotated and times `scale`, keys rotated. Equals
    // stacking rotate(q, 0, scale) and rotate(k, 0) bit for bit, in one pass.
    at::Tensor rotate_queries_keys(const at::Tensor& qk, double scale) const;
    int64_t max_positions() const { return cos_.defined() ? cos_.size(0) : 0; }

private:
    // x * cos + swap_pairs(x) * sin over the last dim; cos and sin broadcast against x.
    static at::Tensor apply(const at::Tensor& x, const at::Tensor& cos, const at::Tensor& sin);

    at::Tensor cos_;         // [P, W]: cos of each pair's angle, repeated for both members
    at::Tensor sin_signed_;  // [P, W]: (-sin, +sin) per pair
    double query_scale_ = 1.0;
    at::Tensor query_cos_, query_sin_;  // [P, W]: cos_ and sin_signed_ times query_scale_
    at::Tensor pair_cos_, pair_sin_;    // [P, 2, W]: (query table, plain table) per position
};

// Keys and values of attention memory, already split into heads and rotated.
struct AttentionMemory {
    at::Tensor keys;    // [B, Tk, h, hd] float32 (a view of [B, Tk, d])
    at::Tensor values;  // [B, Tk, h, hd] float32
};

struct AttentionOptions {
    int64_t d_model = 128;  // d
    int64_t heads = 4;      // h; d % h == 0
};

// Multi-head self-attention with rotary queries and keys: one fused q/k/v projection.
class SelfAttentionImpl : public torch::nn::Module {
public:
    explicit SelfAttentionImpl(const AttentionOptions& options);
    // x: [B, T, d] -> [B, T, d]; positions 0 .. T-1.
    at::Tensor forward(const at::Tensor& x, const RotaryEmbedding& rotary);

    torch::nn::Linear qkv{nullptr};
    torch::nn::Linear out{nullptr};

private:
    AttentionOptions options_;
};
TORCH_MODULE(SelfAttention);

// Multi-head cross-attention from the motion tokens to a memory whose keys and values may be
// computed ahead (memory()) and concatenated from parts (condition tokens, time tokens).
class CrossAttentionImpl : public torch::nn::Module {
public:
    explicit CrossAttentionImpl(const AttentionOptions& options);
    // memory_tokens: [B, Tm, d] (already normalized) at positions offset .. offset + Tm - 1.
    AttentionMemory memory(const at::Tensor& memory_tokens, int64_t offset,
                           const RotaryEmbedding& rotary);
    // x: [B, T, d] at positions 0 .. T-1 -> [B, T, d]. Memory parts are concatenated in order.
    at::Tensor forward(const at::Tensor& x, const AttentionMemory& first,
                       const AttentionMemory& second, const RotaryEmbedding& rotary);

    torch::nn::Linear q{nullptr};
    torch::nn::Linear kv{nullptr};
    torch::nn::Linear out{nullptr};

private:
    AttentionOptions options_;
};
TORCH_MODULE(CrossAttention);

struct FeedForwardOptions {
    int64_t d_model = 128;  // d
    int64_t ff_dim = 512;   // hidden width
    double dropout = 0.1;   // on the hidden layer, in training
};

// A rank-r update of a linear map W (LoRA, Hu et al. 2022): y = W x + up (down x), per row.
struct LowRankUpdate {
    at::Tensor down;  // [B or 1, r, in] float32
    at::Tensor up;    // [B or 1, out, r] float32
    bool defined() const { return down.defined(); }
    // x: [B, T, in] -> up (down x): [B, T, out].
    at::Tensor apply(const at::Tensor& x) const;
};

// linear2(dropout(gelu(linear1(x)))), plus `update` of linear2 when given.
class FeedForwardImpl : public torch::nn::Module {
public:
    explicit FeedForwardImpl(const FeedForwardOptions& options);
    at::Tensor forward(const at::Tensor& x,
                       const LowRankUpdate& update = {});  // [B, T, d] -> [B, T, d]

    torch::nn::Linear linear1{nullptr};
    torch::nn::Linear linear2{nullptr};

private:
    FeedForwardOptions options_;
};
TORCH_MODULE(FeedForward);

struct LayerOptions {
    int64_t d_model = 128;
    int64_t heads = 4;
    int64_t ff_dim = 512;
    double dropout = 0.1;  // on each sublayer output, in training
};

// Pre-LN transformer encoder layer (self-attention, feed-forward) over the condition tokens.
class EncoderLayerImpl : public torch::nn::Module {
public:
    explicit EncoderLayerImpl(const LayerOptions& options);
    at::Tensor forward(const at::Tensor& x, const RotaryEmbedding& rotary);  // [B, T, d]

    torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
    SelfAttention self_attn{nullptr};
    FeedForward ff{nullptr};

private:
    LayerOptions options_;
};
TORCH_MODULE(EncoderLayer);

// The condition tokens' mean, projected into the FiLM input (EDGE's non_attn_cond_projection):
// linear2(silu(linear1(norm(x)))).
class ConditionSummaryImpl : public torch::nn::Module {
public:
    explicit ConditionSummaryImpl(int64_t d_model);
    at::Tensor forward(const at::Tensor& pooled);  // [B, d] -> [B, d]

    torch::nn::LayerNorm norm{nullptr};
    torch::nn::Linear linear1{nullptr}, linear2{nullptr};
};
TORCH_MODULE(ConditionSummary);

// FiLM of one decoder layer for one diffusion time: out = x + (1 + s) * sublayer + b.
struct LayerFilm {
    at::Tensor scale[3];  // [B, 1, d]: 1 + s for self-attention, cross-attention, feed-forward
    at::Tensor shift[3];  // [B, 1, d]: b for the same
};

// Pre-LN decoder layer: self-attention, cross-attention, feed-forward, each output
// FiLM-modulated before its residual (EDGE's FiLMTransformerDecoderLayer).
class DecoderLayerImpl : public torch::nn::Module {
public:
    explicit DecoderLayerImpl(const LayerOptions& options);
    // film_input: [B, d], Mish already applied (shared by all layers) -> this layer's FiLM.
    LayerFilm film(const at::Tensor& film_input);
    // x: [B, T, d]; memory parts as for CrossAttention. With `rows` ([B'] int64 in [0, B)), x
    // holds distinct inputs and output row r continues from input rows[r]: the self-attention
    // sublayer (everything before its FiLM) runs once per distinct input, the rest per row
    // (FiLM, memory). Returns [B', T, d] then, equal to forward(x.index_select(0, rows), ...).
    // ff_update: a style's low-rank update of the feed-forward output (rows as the states').
    at::Tensor forward(const at::Tensor& x, const AttentionMemory& condition_memory,
                       const AttentionMemory& time_memory, const LayerFilm& film,
                       const RotaryEmbedding& rotary, const at::Tensor& rows = {},
                       const LowRankUpdate& ff_update = {});

    torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr};
    SelfAttention self_attn{nullptr};
    CrossAttention cross_attn{nullptr};
    FeedForward ff{nullptr};
    torch::nn::Linear film1{nullptr}, film2{nullptr}, film3{nullptr};

private:
    LayerOptions options_;
};
TORCH_MODULE(DecoderLayer);

// A style's input to a style-conditioned model (DenoiserConfig::styles > 0): a vector added to
// the FiLM input of every decoder layer (with the pooled condition and the time), optional
// offsets of every layer's FiLM vectors (a site adapter's "film" part), and optional low-rank
// updates of every layer's feed-forward output and of the output projection (config.h
// kLowRank). Rows broadcast: batch 1 serves any batch; a batch of B gives each row its own
// style (training, per-row gradients).
struct StyleCondition {
    at::Tensor embedding;   // [B or 1, d] float32
    at::Tensor film_scale;  // [B or 1, L, 3, d] float32, added to each sublayer's 1 + s; or none
    at::Tensor film_shift;  // [B or 1, L, 3, d] float32, added to each sublayer's b; or none
    at::Tensor ff_down;     // [B or 1, L, r, ff_dim] float32; or none
    at::Tensor ff_up;       // [B or 1, L, d, r] float32; or none
    at::Tensor out_down;    // [B or 1, r, d] float32; or none
    at::Tensor out_up;      // [B or 1, F, r] float32; or none
};

// Everything that depends only on the condition signal (and the style): computed once per
// training batch, or once per transfer.
struct ConditionState {
    int64_t frames = 0;                    // T of the condition
    at::Tensor summary;                    // [B, d]: pooled condition (+ style), FiLM input part
    std::vector<AttentionMemory> memory;   // per decoder layer: condition tokens' keys/values
    at::Tensor film_scale;                 // [B or 1, L, 3, d]: the style's FiLM offsets, or none
    at::Tensor film_shift;                 // [B or 1, L, 3, d]
    std::vector<LowRankUpdate> ff_update;  // per decoder layer: the style's, or empty
    LowRankUpdate out_update;              // of the output projection, or none
};

// Everything that depends on the diffusion time (given a condition): per decoder layer, the
// FiLM vectors and the keys/values of the two time tokens.
struct TimeState {
    std::vector<LayerFilm> film;
    std::vector<AttentionMemory> memory;
};

// The step-independent work of one transfer: the condition once, the time for each step of a
// fixed grid. forward_cached(x, i, cache) equals forward(x, timesteps[i], cond).
struct DenoiserCache {
    ConditionState condition;
    std::vector<int64_t> timesteps;  // the grid
    std::vector<TimeState> steps;    // one per grid timestep
};

class DenoiserImpl : public torch::nn::Module {
public:
    explicit DenoiserImpl(const DenoiserConfig& config);

    // x_t: [B, T, F] float32 noisy standardized features; t: [B] int64 timesteps in [0, 1000);
    // cond: [B, T, C] float32 standardized condition; keep_condition: [B] bool (undefined =
    // keep all): where false, the learned null condition replaces cond (classifier-free
    // dropout). T <= config.frames. Returns the predicted x0: [B, T, F] float32.
    at::Tensor forward(const at::Tensor& x_t, const at::Tensor& t, const at::Tensor& cond,
                       const at::Tensor& keep_condition = {});

    // forward() with an explicit style (a style-conditioned model only; rows as StyleCondition).
    // Not an overload of forward: torch::nn::ModuleHolder's call operator needs one forward.
    at::Tensor forward_styled(const at::Tensor& x_t, const at::Tensor& t, const at::Tensor& cond,
                              const at::Tensor& keep_condition, const StyleCondition& style);

    // The pieces of forward(), for callers that reuse work across diffusion steps. `style`
    // null: the model's own style (set_style), else the null style.
    ConditionState encode_condition(const at::Tensor& cond, const at::Tensor& keep_condition = {},
                                    const StyleCondition* style = nullptr);
    // t: [B] int64, or [1] to broadcast over the condition's batch.
    TimeState encode_time(const at::Tensor& t, const ConditionState& condition);
    // x_t: [B, T, F] -> x0 [B, T, F]. With `rows` ([B'] int64 in [0, B)): x_t holds distinct
    // inputs, output row r takes input rows[r] under the states' row r, and the result is
    // [B', T, F], equal to decode(x_t.index_select(0, rows), ...) within GEMM rounding; the
    // input projection and the first layer's self-attention run once per distinct input
    // (classifier-free guidance feeds one x_t to a conditioned and a null row).
    at::Tensor decode(const at::Tensor& x_t, const ConditionState& condition, const TimeState& time,
                      const at::Tensor& rows = {});

    // Condition and time states for every timestep of `timesteps` (cond: [B, T, C]); the time
    // states of all steps are computed in one batch (equal to encode_time per step within
    // float rounding, ~1e-7 relative).
    DenoiserCache prepare(const at::Tensor& cond, const std::vector<int64_t>& timesteps,
                          const at::Tensor& keep_condition = {});
    // x_t: [B, T, F] with the cache's B (or cache batch 1); step_index into cache.timesteps.
    // rows as for decode (then the cache's B is rows' length). Without grad mode it runs in
    // c10::InferenceMode (the result is a normal tensor).
    at::Tensor forward_cached(const at::Tensor& x_t, size_t step_index, const DenoiserCache& cache,
                              const at::Tensor& rows = {});

    const DenoiserConfig& config() const { return config_; }

    // Style-conditioned models (config.styles > 0): the style every call without an explicit
    // one uses, so that a base model bound to one style (a public style's row, or a site's
    // adapter) is a model of that style for sampling and transfer. Checks the shapes.
    void set_style(const StyleCondition& style);
    const StyleCondition& style() const { return style_; }
    // Row `index` of the style table (0: the null style; 1..styles the public styles).
    StyleCondition table_style(int64_t index) const;

    torch::nn::Linear input_projection{nullptr};
    torch::nn::Linear cond_projection{nullptr};
    torch::nn::ModuleList cond_encoder{nullptr};
    at::Tensor null_cond_tokens;  // [1, frames, d]
    at::Tensor null_cond_hidden;  // [1, d]
    ConditionSummary cond_summary{nullptr};
    torch::nn::Linear time_mlp{nullptr};
    torch::nn::Linear time_film{nullptr};
    torch::nn::Linear time_tokens{nullptr};
    torch::nn::LayerNorm memory_norm{nullptr};
    torch::nn::ModuleList decoder{nullptr};
    torch::nn::Linear output_projection{nullptr};
    at::Tensor style_embeddings;  // [styles + 1, d] when config.styles > 0 (row 0: null style)

private:
    // Adds the condition state's FiLM offsets of `layer` to `film` (rows as the state's).
    void add_style_film(LayerFilm& film, const ConditionState& condition, size_t layer) const;

    DenoiserConfig config_;
    StyleCondition style_;  // set_style; undefined: the null style
    RotaryEmbedding rotary_;
    std::vector<DecoderLayer> decoder_layers_;
    std::vector<EncoderLayer> encoder_layers_;
};
TORCH_MODULE(Denoiser);

// Sinusoidal embedding of integer timesteps: t [B] int64 -> [B, width] float32, (sin, cos).
at::Tensor timestep_embedding(const at::Tensor& t, int64_t width);

// Sets requires_grad(false) on every parameter: sampling and KMCG need gradients with respect
// to the motion only.
void freeze(torch::nn::Module& module);

// Name -> shape of the module's parameters, for comparison with expected_tensors().
std::map<std::string, std::vector<int64_t>> parameter_shapes(const torch::nn::Module& module);

}  // namespace sb::model
