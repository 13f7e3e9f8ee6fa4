#include "common/model/denoiser.h"

#include <torch/torch.h>

#include <cmath>

#include "common/model/attention.h"
#include "common/model/capture.h"

namespace sb::model {

namespace {

torch::nn::Linear make_linear(torch::nn::Module& parent, const std::string& name, int64_t in,
                              int64_t out) {
    return parent.register_module(name, torch::nn::Linear(torch::nn::LinearOptions(in, out)));
}

torch::nn::LayerNorm make_norm(torch::nn::Module& parent, const std::string& name, int64_t d) {
    return parent.register_module(name,
                                  torch::nn::LayerNorm(torch::nn::LayerNormOptions({d}).eps(1e-5)));
}

// [B, T, d] -> [B, T, h, hd] (a view).
at::Tensor split_heads(const at::Tensor& x, int64_t heads) {
    return x.view({x.size(0), x.size(1), heads, x.size(2) / heads});
}

}  // namespace

// ---- RotaryEmbedding ---------------------------------------------------------------------

RotaryEmbedding::RotaryEmbedding(int64_t width, int64_t max_positions, double base,
                                 double query_scale)
    : query_scale_(query_scale) {
    TORCH_CHECK(width > 0 && width % 2 == 0, "rotary width must be even, got ", width);
    TORCH_CHECK(max_positions > 0, "rotary needs max_positions > 0, got ", max_positions);
    auto pair = torch::arange(width / 2, torch::kDouble);
    auto inverse_frequency = torch::pow(base, -2.0 * pair / static_cast<double>(width));
    auto position = torch::arange(max_positions, torch::kDouble);
    auto angle = position.unsqueeze(1) * inverse_frequency.unsqueeze(0);   // [P, W/2]
    cos_ = angle.cos().repeat_interleave(2, /*dim=*/1).to(torch::kFloat);  // [P, W]
    auto sin = angle.sin();
    sin_signed_ =
        torch::stack({-sin, sin}, /*dim=*/-1).view({max_positions, width}).to(torch::kFloat);
    // The same float products rotate() would form per call (table * scale).
    query_cos_ = cos_ * query_scale;
    query_sin_ = sin_signed_ * query_scale;
    pair_cos_ = torch::stack({query_cos_, cos_}, /*dim=*/1);  // [P, 2, W]
    pair_sin_ = torch::stack({query_sin_, sin_signed_}, /*dim=*/1);
}

at::Tensor RotaryEmbedding::apply(const at::Tensor& x, const at::Tensor& cos,
                                  const at::Tensor& sin) {
    // x * cos + swap_pairs(x) * (-sin, sin), fused (attention.h).
    if (x.dim() == 3) {
        return rotate_pairs(x.unsqueeze(2), cos.unsqueeze(1), sin.unsqueeze(1)).squeeze(2);
    }
    return rotate_pairs(x, cos, sin);
}

at::Tensor RotaryEmbedding::rotate(const at::Tensor& x, int64_t offset, double scale) const {
    TORCH_CHECK(x.dim() == 3 || x.dim() == 4, "rotary expects [B, T, W] or [B, T, N, W], got ",
                x.sizes());
    const int64_t frames = x.size(1);
    const int64_t width = x.size(-1);
    TORCH_CHECK(cos_.defined() && width == cos_.size(1), "rotary of width ",
                cos_.defined() ? cos_.size(1) : 0, " applied to ", x.sizes());
    TORCH_CHECK(offset >= 0 && offset + frames <= cos_.size(0), "rotary positions ", offset, "..",
                offset + frames - 1, " exceed the table of ", cos_.size(0));
    at::Tensor cos, sin;
    if (scale == query_scale_ && x.scalar_type() == cos_.scalar_type()) {
        cos = query_cos_.narrow(0, offset, frames);
        sin = query_sin_.narrow(0, offset, frames);
    } else {
        cos = cos_.narrow(0, offset, frames);
        sin = sin_signed_.narrow(0, offset, frames);
        if (x.scalar_type() !=
            cos.scalar_type()) {  // a model converted to double (gradient checks)
            cos = cos.to(x.scalar_type());
            sin = sin.to(x.scalar_type());
        }
        if (scale != 1.0) {
            cos = cos * scale;
            sin = sin * scale;
        }
    }
    if (x.dim() == 4) {
        cos = cos.unsqueeze(1);  // [T, 1, W]
        sin = sin.unsqueeze(1);
    }
    return apply(x, cos, sin);
}

at::Tensor RotaryEmbedding::rotate_queries_keys(const at::Tensor& qk, double scale) const {
    TORCH_CHECK(qk.dim() == 4 && qk.size(2) == 2,
                "rotary expects queries and keys [B, T, 2, W], got ", qk.sizes());
    const int64_t frames = qk.size(1);
    if (scale != query_scale_ || qk.scalar_type() != cos_.scalar_type() || qk.stride(3) != 1) {
        return at::stack({rotate(qk.select(2, 0), 0, scale), rotate(qk.select(2, 1), 0)},
                         /*dim=*/2);
    }
    TORCH_CHECK(qk.size(3) == cos_.size(1), "rotary of width ", cos_.size(1), " applied to ",
                qk.sizes());
    TORCH_CHECK(frames <= cos_.size(0), "rotary positions 0..", frames - 1, " exceed the table of ",
                cos_.size(0));
    return apply(qk, pair_cos_.narrow(0, 0, frames), pair_sin_.narrow(0, 0, frames));
}

// ---- attention -----------------------------------------------------------------------------

SelfAttentionImpl::SelfAttentionImpl(const AttentionOptions& options) : options_(options) {
    qkv = make_linear(*this, "qkv", options.d_model, 3 * options.d_model);
    out = make_linear(*this, "out", options.d_model, options.d_model);
}

at::Tensor SelfAttentionImpl::forward(const at::Tensor& x, const RotaryEmbedding& rotary) {
    TORCH_CHECK(x.dim() == 3 && x.size(2) == options_.d_model, "self-attention expects [B, T, ",
                options_.d_model, "], got ", x.sizes());
    const int64_t batch = x.size(0), frames = x.size(1), d = options_.d_model;
    const int64_t h = options_.heads;
    const double scale = 1.0 / std::sqrt(static_cast<double>(d / h));
    at::Tensor projected =
        apply_linear(*qkv, x).view({batch, frames, 3, d});  // [B, T, (q, k, v), d]
    at::Tensor rotated =
        rotary.rotate_queries_keys(projected.narrow(2, 0, 2), scale);  // [B, T, 2, d]
    at::Tensor q = rotated.select(2, 0);
    at::Tensor k = rotated.select(2, 1);
    at::Tensor v = projected.select(2, 2);
    return apply_linear(
        *out, multi_head_attention(split_heads(q, h), split_heads(k, h), split_heads(v, h)));
}

CrossAttentionImpl::CrossAttentionImpl(const AttentionOptions& options) : options_(options) {
    q = make_linear(*this, "q", options.d_model, options.d_model);
    kv = make_linear(*this, "kv", options.d_model, 2 * options.d_model);
    out = make_linear(*this, "out", options.d_model, options.d_model);
}

AttentionMemory CrossAttentionImpl::memory(const at::Tensor& memory_tokens, int64_t offset,
                                           const RotaryEmbedding& rotary) {
    TORCH_CHECK(memory_tokens.dim() == 3 && memory_tokens.size(2) == options_.d_model,
                "cross-attention memory expects [B, Tm, ", options_.d_model, "], got ",
                memory_tokens.sizes());
    const int64_t batch = memory_tokens.size(0), frames = memory_tokens.size(1);
    at::Tensor projected =
        apply_linear(*kv, memory_tokens).view({batch, frames, 2, options_.d_model});
    at::Tensor k = rotary.rotate(projected.select(2, 0), offset);
    return {split_heads(k, options_.heads),
            split_heads(projected.select(2, 1).contiguous(), options_.heads)};
}

at::Tensor CrossAttentionImpl::forward(const at::Tensor& x, const AttentionMemory& first,
                                       const AttentionMemory& second,
                                       const RotaryEmbedding& rotary) {
    TORCH_CHECK(x.dim() == 3 && x.size(2) == options_.d_model, "cross-attention expects [B, T, ",
                options_.d_model, "], got ", x.sizes());
    const int64_t batch = x.size(0), h = options_.heads;
    const double scale = 1.0 / std::sqrt(static_cast<double>(options_.d_model / h));
    auto batched = [batch](const at::Tensor& t) {
        TORCH_CHECK(t.size(0) == batch || t.size(0) == 1, "cross-attention memory of batch ",
                    t.size(0), " for queries of batch ", batch);
        return t.size(0) == batch ? t : t.expand({batch, t.size(1), t.size(2), t.size(3)});
    };
    at::Tensor keys = at::cat({batched(first.keys), batched(second.keys)}, /*dim=*/1);
    at::Tensor values = at::cat({batched(first.values), batched(second.values)}, /*dim=*/1);
    at::Tensor query = rotary.rotate(apply_linear(*q, x), 0, scale);
    return apply_linear(*out, multi_head_attention(split_heads(query, h), keys, values));
}

// ---- feed-forward and layers -----------------------------------------------------------------

FeedForwardImpl::FeedForwardImpl(const FeedForwardOptions& options) : options_(options) {
    linear1 = make_linear(*this, "linear1", options.d_model, options.ff_dim);
    linear2 = make_linear(*this, "linear2", options.ff_dim, options.d_model);
}

at::Tensor LowRankUpdate::apply(const at::Tensor& x) const {
    // [B, T, in] x [B or 1, in, r] -> [B, T, r], then x [B or 1, r, out] -> [B, T, out].
    return at::matmul(at::matmul(x, down.transpose(1, 2)), up.transpose(1, 2));
}

at::Tensor FeedForwardImpl::forward(const at::Tensor& x, const LowRankUpdate& update) {
    at::Tensor hidden = at::gelu(apply_linear(*linear1, x));
    hidden = byte_dropout(hidden, options_.dropout, is_training());
    at::Tensor out = apply_linear(*linear2, hidden);
    return update.defined() ? out + update.apply(hidden) : out;
}

EncoderLayerImpl::EncoderLayerImpl(const LayerOptions& options) : options_(options) {
    norm1 = make_norm(*this, "norm1", options.d_model);
    self_attn = register_module("self_attn",
                                SelfAttention(AttentionOptions{options.d_model, options.heads}));
    norm2 = make_norm(*this, "norm2", options.d_model);
    ff = register_module(
        "ff", FeedForward(FeedForwardOptions{options.d_model, options.ff_dim, options.dropout}));
}

at::Tensor EncoderLayerImpl::forward(const at::Tensor& x, const RotaryEmbedding& rotary) {
    at::Tensor y =
        x + byte_dropout(self_attn(apply_norm(*norm1, x), rotary), options_.dropout, is_training());
    return y + byte_dropout(ff(apply_norm(*norm2, y)), options_.dropout, is_training());
}

ConditionSummaryImpl::ConditionSummaryImpl(int64_t d_model) {
    norm = make_norm(*this, "norm", d_model);
    linear1 = make_linear(*this, "linear1", d_model, d_model);
    linear2 = make_linear(*this, "linear2", d_model, d_model);
}

at::Tensor ConditionSummaryImpl::forward(const at::Tensor& pooled) {
    return apply_linear(*linear2, at::silu(apply_linear(*linear1, apply_norm(*norm, pooled))));
}

DecoderLayerImpl::DecoderLayerImpl(const LayerOptions& options) : options_(options) {
    const int64_t d = options.d_model;
    norm1 = make_norm(*this, "norm1", d);
    self_attn = register_module("self_attn", SelfAttention(AttentionOptions{d, options.heads}));
    film1 = make_linear(*this, "film1", d, 2 * d);
    norm2 = make_norm(*this, "norm2", d);
    cross_attn = register_module("cross_attn", CrossAttention(AttentionOptions{d, options.heads}));
    film2 = make_linear(*this, "film2", d, 2 * d);
    norm3 = make_norm(*this, "norm3", d);
    ff = register_module("ff", FeedForward(FeedForwardOptions{d, options.ff_dim, options.dropout}));
    film3 = make_linear(*this, "film3", d, 2 * d);
}

LayerFilm DecoderLayerImpl::film(const at::Tensor& film_input) {
    TORCH_CHECK(film_input.dim() == 2 && film_input.size(1) == options_.d_model,
                "FiLM input expects [B, ", options_.d_model, "], got ", film_input.sizes());
    LayerFilm result;
    torch::nn::Linear* films[3] = {&film1, &film2, &film3};
    for (int i = 0; i < 3; ++i) {
        at::Tensor both = apply_linear(**films[i], film_input).unsqueeze(1);  // [B, 1, 2d]
        auto parts = both.chunk(2, /*dim=*/-1);
        result.scale[i] = parts[0] + 1.0;
        result.shift[i] = parts[1];
    }
    return result;
}

at::Tensor DecoderLayerImpl::forward(const at::Tensor& x, const AttentionMemory& condition_memory,
                                     const AttentionMemory& time_memory, const LayerFilm& film,
                                     const RotaryEmbedding& rotary, const at::Tensor& rows,
                                     const LowRankUpdate& ff_update) {
    auto modulated = [&](const at::Tensor& residual, const at::Tensor& sublayer, int i) {
        return at::addcmul(residual + film.shift[i],
                           byte_dropout(sublayer, options_.dropout, is_training()), film.scale[i]);
    };
    at::Tensor attended = self_attn(apply_norm(*norm1, x), rotary);
    at::Tensor y = rows.defined()
                       ? modulated(x.index_select(0, rows), attended.index_select(0, rows), 0)
                       : modulated(x, attended, 0);
    y = modulated(y, cross_attn(apply_norm(*norm2, y), condition_memory, time_memory, rotary), 1);
    return modulated(y, ff(apply_norm(*norm3, y), ff_update), 2);
}

// ---- Denoiser ----------------------------------------------------------------------------

DenoiserImpl::DenoiserImpl(const DenoiserConfig& config) : config_(config) {
    Status valid = config.validate();
    TORCH_CHECK(valid.ok(), valid.message());
    const int64_t d = config.d_model;
    const LayerOptions layer{d, config.heads, config.ff_dim, config.dropout};

    input_projection = make_linear(*this, "input_projection", config.feature_dim, d);
    cond_projection = make_linear(*this, "cond_projection", config.condition_dim, d);
    cond_encoder = register_module("cond_encoder", torch::nn::ModuleList());
    for (int64_t i = 0; i < config.cond_layers; ++i) {
        EncoderLayer encoder_layer(layer);
        cond_encoder->push_back(encoder_layer);
        encoder_layers_.push_back(encoder_layer);
    }
    null_cond_tokens = register_parameter("null_cond_tokens", torch::randn({1, config.frames, d}));
    null_cond_hidden = register_parameter("null_cond_hidden", torch::randn({1, d}));
    cond_summary = register_module("cond_summary", ConditionSummary(d));
    time_mlp = make_linear(*this, "time_mlp", d, 4 * d);
    time_film = make_linear(*this, "time_film", 4 * d, d);
    time_tokens = make_linear(*this, "time_tokens", 4 * d, 2 * d);
    memory_norm = make_norm(*this, "memory_norm", d);
    decoder = register_module("decoder", torch::nn::ModuleList());
    for (int64_t i = 0; i < config.layers; ++i) {
        DecoderLayer decoder_layer(layer);
        decoder->push_back(decoder_layer);
        decoder_layers_.push_back(decoder_layer);
    }
    output_projection = make_linear(*this, "output_projection", d, config.feature_dim);
    if (config.styles > 0) {
        // Small at first: the base starts as a model of every style at once.
        style_embeddings =
            register_parameter("style_embeddings", torch::randn({config.styles + 1, d}) * 0.02);
    }
    // Memory positions: condition tokens 0..T-1, then the two time tokens. Queries are scaled
    // by 1 / sqrt(hd) in the rotation (SelfAttention, CrossAttention).
    rotary_ = RotaryEmbedding(d, config.frames + 2, /*base=*/10000.0,
                              1.0 / std::sqrt(static_cast<double>(d / config.heads)));
}

StyleCondition DenoiserImpl::table_style(int64_t index) const {
    TORCH_CHECK(config_.styles > 0, "this model has no style table");
    TORCH_CHECK(index >= 0 && index <= config_.styles, "style row ", index, " outside 0..",
                config_.styles);
    StyleCondition style;
    style.embedding = style_embeddings.narrow(0, index, 1);
    return style;
}

void DenoiserImpl::set_style(const StyleCondition& style) {
    TORCH_CHECK(config_.styles > 0, "set_style on a model without style input");
    const int64_t d = config_.d_model, layers = config_.layers;
    TORCH_CHECK(style.embedding.defined() && style.embedding.dim() == 2 &&
                    style.embedding.size(0) == 1 && style.embedding.size(1) == d,
                "expected a style embedding [1, ", d, "], got ", style.embedding.sizes());
    for (const at::Tensor* film : {&style.film_scale, &style.film_shift}) {
        TORCH_CHECK(!film->defined() || film->sizes() == at::IntArrayRef({1, layers, 3, d}),
                    "expected style FiLM offsets [1, ", layers, ", 3, ", d, "], got ",
                    film->sizes());
    }
    TORCH_CHECK(style.film_scale.defined() == style.film_shift.defined(),
                "style FiLM offsets need both scale and shift");
    const int64_t r = kAdapterRank, ff = config_.ff_dim, features = config_.feature_dim;
    const std::pair<const at::Tensor*, std::vector<int64_t>> updates[] = {
        {&style.ff_down, {1, layers, r, ff}},
        {&style.ff_up, {1, layers, d, r}},
        {&style.out_down, {1, r, d}},
        {&style.out_up, {1, features, r}}};
    for (const auto& [tensor, shape] : updates) {
        TORCH_CHECK(tensor->defined() == style.ff_down.defined(),
                    "a style's low-rank updates come all four or none");
        TORCH_CHECK(!tensor->defined() || tensor->sizes() == at::IntArrayRef(shape),
                    "expected a style low-rank update ", at::IntArrayRef(shape), ", got ",
                    tensor->sizes());
    }
    TORCH_CHECK(!style.ff_down.defined() || style.film_scale.defined(),
                "a style's low-rank updates need its FiLM offsets");
    style_ = style;
}

void DenoiserImpl::add_style_film(LayerFilm& film, const ConditionState& condition,
                                  size_t layer) const {
    if (!condition.film_scale.defined()) return;
    const auto l = static_cast<int64_t>(layer);
    for (int j = 0; j < 3; ++j) {
        // [B or 1, L, 3, d] -> [B or 1, 1, d], broadcast against [B, 1, d].
        film.scale[j] = film.scale[j] + condition.film_scale.select(1, l).select(1, j).unsqueeze(1);
        film.shift[j] = film.shift[j] + condition.film_shift.select(1, l).select(1, j).unsqueeze(1);
    }
}

ConditionState DenoiserImpl::encode_condition(const at::Tensor& cond,
                                              const at::Tensor& keep_condition,
                                              const StyleCondition* style) {
    TORCH_CHECK(cond.dim() == 3 && cond.size(2) == config_.condition_dim, "expected cond [B, T, ",
                config_.condition_dim, "], got ", cond.sizes());
    const int64_t batch = cond.size(0), frames = cond.size(1);
    TORCH_CHECK(frames >= 1 && frames <= config_.frames, "condition of ", frames,
                " frames; this model takes 1..", config_.frames);
    at::Tensor tokens = apply_linear(*cond_projection, cond);  // [B, T, d]
    for (auto& layer : encoder_layers_) tokens = layer(tokens, rotary_);
    at::Tensor summary = cond_summary(tokens.mean(/*dim=*/1));  // [B, d]
    if (keep_condition.defined()) {
        TORCH_CHECK(keep_condition.dim() == 1 && keep_condition.size(0) == batch &&
                        keep_condition.scalar_type() == at::kBool,
                    "expected keep_condition [", batch, "] bool, got ", keep_condition.sizes(), " ",
                    keep_condition.scalar_type());
        tokens = select_parameter(keep_condition, tokens, null_cond_tokens);
        summary = select_parameter(keep_condition, summary, null_cond_hidden);
    }
    ConditionState state;
    if (config_.styles > 0) {
        // After the null condition's selection: dropping the path keeps the style.
        const StyleCondition& chosen =
            style ? *style : (style_.embedding.defined() ? style_ : table_style(0));
        TORCH_CHECK(chosen.embedding.dim() == 2 && chosen.embedding.size(1) == config_.d_model &&
                        (chosen.embedding.size(0) == 1 || chosen.embedding.size(0) == batch),
                    "expected a style embedding [1 or ", batch, ", ", config_.d_model, "], got ",
                    chosen.embedding.sizes());
        summary = summary + chosen.embedding;
        state.film_scale = chosen.film_scale;
        state.film_shift = chosen.film_shift;
        if (chosen.ff_down.defined()) {
            for (int64_t l = 0; l < config_.layers; ++l) {
                state.ff_update.push_back({chosen.ff_down.select(1, l), chosen.ff_up.select(1, l)});
            }
            state.out_update = {chosen.out_down, chosen.out_up};
        }
    } else {
        TORCH_CHECK(style == nullptr, "a style given to a model without style input");
    }
    state.frames = frames;
    state.summary = summary;
    at::Tensor memory = apply_norm(*memory_norm, tokens);
    for (auto& layer : decoder_layers_) {
        state.memory.push_back(layer->cross_attn->memory(memory, 0, rotary_));
    }
    return state;
}

TimeState DenoiserImpl::encode_time(const at::Tensor& t, const ConditionState& condition) {
    TORCH_CHECK(t.dim() == 1 && t.scalar_type() == at::kLong, "expected t [B] int64, got ",
                t.sizes(), " ", t.scalar_type());
    TORCH_CHECK(condition.summary.defined(), "encode_time needs an encoded condition");
    const int64_t d = config_.d_model;
    at::Tensor embedding = timestep_embedding(t, d).to(time_mlp->weight.scalar_type());
    at::Tensor hidden = at::mish(apply_linear(*time_mlp, embedding));  // [Bt, 4d]
    at::Tensor film_input =
        at::mish(apply_linear(*time_film, hidden) + condition.summary);  // [B, d]
    at::Tensor tokens =
        apply_norm(*memory_norm, apply_linear(*time_tokens, hidden).view({t.size(0), 2, d}));
    TimeState state;
    for (size_t i = 0; i < decoder_layers_.size(); ++i) {
        auto& layer = decoder_layers_[i];
        state.film.push_back(layer->film(film_input));
        add_style_film(state.film.back(), condition, i);
        state.memory.push_back(layer->cross_attn->memory(tokens, condition.frames, rotary_));
    }
    return state;
}

at::Tensor DenoiserImpl::decode(const at::Tensor& x_t, const ConditionState& condition,
                                const TimeState& time, const at::Tensor& rows) {
    TORCH_CHECK(x_t.dim() == 3 && x_t.size(2) == config_.feature_dim, "expected x_t [B, T, ",
                config_.feature_dim, "], got ", x_t.sizes());
    TORCH_CHECK(x_t.size(1) == condition.frames, "x_t has ", x_t.size(1),
                " frames but the condition has ", condition.frames);
    TORCH_CHECK(time.film.size() == decoder_layers_.size(), "time state of ", time.film.size(),
                " layers for a model of ", decoder_layers_.size());
    TORCH_CHECK(!rows.defined() || (rows.dim() == 1 && rows.scalar_type() == at::kLong),
                "expected rows [B'] int64, got ", rows.sizes());
    // Every layer mixes the rows' own states after its first sublayer, so only the input
    // projection and the first self-attention can run on the distinct inputs.
    at::Tensor x = apply_linear(*input_projection, x_t);
    const bool updated = !condition.ff_update.empty();
    for (size_t i = 0; i < decoder_layers_.size(); ++i) {
        x = decoder_layers_[i](x, condition.memory[i], time.memory[i], time.film[i], rotary_,
                               i == 0 ? rows : at::Tensor(),
                               updated ? condition.ff_update[i] : LowRankUpdate{});
    }
    at::Tensor out = apply_linear(*output_projection, x);
    return condition.out_update.defined() ? out + condition.out_update.apply(x) : out;
}

at::Tensor DenoiserImpl::forward(const at::Tensor& x_t, const at::Tensor& t, const at::Tensor& cond,
                                 const at::Tensor& keep_condition) {
    TORCH_CHECK(x_t.dim() == 3 && cond.dim() == 3 && x_t.size(0) == cond.size(0) &&
                    x_t.size(1) == cond.size(1),
                "expected x_t [B, T, F] and cond [B, T, C], got ", x_t.sizes(), " and ",
                cond.sizes());
    TORCH_CHECK(t.dim() == 1 && t.size(0) == x_t.size(0), "expected t [", x_t.size(0), "], got ",
                t.sizes());
    ConditionState condition = encode_condition(cond, keep_condition);
    return decode(x_t, condition, encode_time(t, condition));
}

at::Tensor DenoiserImpl::forward_styled(const at::Tensor& x_t, const at::Tensor& t,
                                        const at::Tensor& cond, const at::Tensor& keep_condition,
                                        const StyleCondition& style) {
    TORCH_CHECK(x_t.dim() == 3 && cond.dim() == 3 && x_t.size(0) == cond.size(0) &&
                    x_t.size(1) == cond.size(1),
                "expected x_t [B, T, F] and cond [B, T, C], got ", x_t.sizes(), " and ",
                cond.sizes());
    TORCH_CHECK(t.dim() == 1 && t.size(0) == x_t.size(0), "expected t [", x_t.size(0), "], got ",
                t.sizes());
    ConditionState condition = encode_condition(cond, keep_condition, &style);
    return decode(x_t, condition, encode_time(t, condition));
}

DenoiserCache DenoiserImpl::prepare(const at::Tensor& cond, const std::vector<int64_t>& timesteps,
                                    const at::Tensor& keep_condition) {
    DenoiserCache cache;
    cache.condition = encode_condition(cond, keep_condition);
    cache.timesteps = timesteps;
    if (timesteps.empty()) return cache;
    // encode_time for every grid time at once (S rows per GEMM instead of S batch-1 passes of
    // ~20 small ops), then split per step. Equal to encode_time(t_i) up to the GEMMs' rounding.
    const ConditionState& condition = cache.condition;
    const int64_t steps = static_cast<int64_t>(timesteps.size());
    const int64_t batch = condition.summary.size(0), d = config_.d_model;
    const at::Tensor t = torch::tensor(timesteps, torch::kLong);  // [S]
    at::Tensor embedding = timestep_embedding(t, d).to(time_mlp->weight.scalar_type());
    at::Tensor hidden = at::mish(time_mlp(embedding));  // [S, 4d]
    // [S, 1, d] + [1, B, d] -> [S * B, d], step-major.
    at::Tensor film_input =
        at::mish(time_film(hidden).unsqueeze(1) + condition.summary.unsqueeze(0))
            .view({steps * batch, d});
    at::Tensor tokens = memory_norm(time_tokens(hidden).view({steps, 2, d}));  // [S, 2, d]
    cache.steps.resize(timesteps.size());
    for (size_t l = 0; l < decoder_layers_.size(); ++l) {
        auto& layer = decoder_layers_[l];
        const LayerFilm film = layer->film(film_input);  // [S * B, 1, d]
        const AttentionMemory memory =
            layer->cross_attn->memory(tokens, condition.frames, rotary_);  // [S, 2, h, hd]
        for (int64_t i = 0; i < steps; ++i) {
            TimeState& state = cache.steps[static_cast<size_t>(i)];
            LayerFilm step_film;
            for (int j = 0; j < 3; ++j) {
                step_film.scale[j] = film.scale[j].narrow(0, i * batch, batch);  // [B, 1, d]
                step_film.shift[j] = film.shift[j].narrow(0, i * batch, batch);
            }
            add_style_film(step_film, condition, l);
            state.film.push_back(step_film);
            state.memory.push_back({memory.keys.narrow(0, i, 1), memory.values.narrow(0, i, 1)});
        }
    }
    return cache;
}

at::Tensor DenoiserImpl::forward_cached(const at::Tensor& x_t, size_t step_index,
                                        const DenoiserCache& cache, const at::Tensor& rows) {
    TORCH_CHECK(step_index < cache.steps.size(), "step ", step_index, " outside the cache's ",
                cache.steps.size(), " steps");
    if (at::GradMode::is_enabled()) {
        return decode(x_t, cache.condition, cache.steps[step_index], rows);
    }
    // No autograd wanted (DDIM inversion, vanilla decoding): inference mode also skips the
    // autograd dispatch and version counters (~2 % of a batch-1 step here). The result is
    // cloned out of it so callers get a normal tensor (in-place updates, requires_grad allowed).
    at::Tensor x0;
    {
        c10::InferenceMode inference;
        x0 = decode(x_t, cache.condition, cache.steps[step_index], rows);
    }
    return x0.clone();
}

// ---- helpers -----------------------------------------------------------------------------

at::Tensor timestep_embedding(const at::Tensor& t, int64_t width) {
    TORCH_CHECK(t.dim() == 1, "expected t [B], got ", t.sizes());
    TORCH_CHECK(width >= 4 && width % 2 == 0, "timestep embedding width must be even, got ", width);
    const int64_t half = width / 2;
    auto frequency = torch::exp(torch::arange(half, torch::kDouble) *
                                (-std::log(10000.0) / static_cast<double>(half - 1)));
    auto angle = t.to(torch::kDouble).unsqueeze(1) * frequency.unsqueeze(0);  // [B, half]
    return torch::cat({angle.sin(), angle.cos()}, /*dim=*/1).to(torch::kFloat);
}

void freeze(torch::nn::Module& module) {
    for (auto& p : module.parameters()) p.set_requires_grad(false);
}

std::map<std::string, std::vector<int64_t>> parameter_shapes(const torch::nn::Module& module) {
    std::map<std::string, std::vector<int64_t>> shapes;
    for (const auto& item : module.named_parameters(/*recurse=*/true)) {
        shapes[item.key()] = item.value().sizes().vec();
    }
    return shapes;
}

}  // namespace sb::model
