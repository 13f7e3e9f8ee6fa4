#include "site_trainer/trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <mutex>
#include <numeric>
#include <random>
#include <tuple>

#include "common/model/model_dir.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "site_trainer/dp_sgd.h"

namespace sb::site {

namespace {

constexpr int64_t kCheckpointVersion = 1;

// The epoch's data order: a Fisher-Yates shuffle driven by a generator seeded from (seed, epoch),
// so a resumed run recomputes it from the epoch number alone.
std::vector<int64_t> epoch_permutation(uint64_t seed, int64_t epoch, int64_t clips) {
    std::vector<int64_t> order(static_cast<size_t>(clips));
    std::iota(order.begin(), order.end(), 0);
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(epoch) + 1);
    for (size_t i = order.size(); i > 1; --i) {
        std::swap(order[i - 1], order[static_cast<size_t>(rng() % i)]);
    }
    return order;
}

// The seed of the DP noise of step `step`: the first 8 bytes of SHA-256 over a label, the secret
// seed and the step. The noise generator is seeded afresh with it before each step's draws, so a
// checkpoint needs only the step count to continue the noise bit for bit, and holds nothing of
// the secret: a CPU generator's saved state starts with its seed (and the rest replays every
// later draw), so saving it put the secret seed into every checkpoint.
uint64_t dp_noise_seed(uint64_t secret, int64_t step) {
    util::Sha256 sha;
    sha.update(std::string_view("stylebridge dp-noise v1"));
    std::array<uint8_t, 16> bytes{};
    for (size_t i = 0; i < 8; ++i) {
        bytes[i] = static_cast<uint8_t>(secret >> (8 * i));
        bytes[8 + i] = static_cast<uint8_t>(static_cast<uint64_t>(step) >> (8 * i));
    }
    sha.update(bytes);
    const std::array<uint8_t, 32> digest = sha.finish();
    uint64_t seed = 0;
    for (size_t i = 0; i < 8; ++i) seed |= static_cast<uint64_t>(digest[i]) << (8 * i);
    return seed;
}

std::string fingerprint_of(const at::Tensor& features, const at::Tensor& condition) {
    util::Sha256 sha;
    for (const at::Tensor& t : {features, condition}) {
        at::Tensor c = t.contiguous();
        for (int64_t s : c.sizes()) sha.update(std::to_string(s) + ",");
        sha.update(std::string_view(static_cast<const char*>(c.data_ptr()), c.nbytes()));
    }
    auto digest = sha.finish();
    return util::to_hex(digest);
}

json::Value options_to_json(const TrainerOptions& o, bool styled) {
    json::Object j;
    // Written only for style-conditioned models, so checkpoints of other runs read as before.
    if (styled) j["style_dropout"] = o.style_dropout;
    if (o.lr_decay_steps > 0) j["lr_decay_steps"] = o.lr_decay_steps;
    j["batch"] = o.batch;
    j["lr"] = o.lr;
    j["weight_decay"] = o.weight_decay;
    j["grad_clip"] = o.grad_clip;
    j["ema_decay"] = o.ema_decay;
    j["cond_dropout"] = o.cond_dropout;
    j["velocity_weight"] = o.velocity_weight;
    // Written only when on, so checkpoints of runs without it read as before.
    if (o.position_weight > 0) j["position_weight"] = o.position_weight;
    j["seed"] = static_cast<int64_t>(o.seed);
    j["loss_window"] = o.loss_window;
    if (o.dp.enabled) {
        json::Object dp;
        dp["noise_multiplier"] = o.dp.noise_multiplier;
        dp["clip_norm"] = o.dp.clip_norm;
        dp["delta"] = o.dp.delta;
        dp["max_epsilon"] = o.dp.max_epsilon;
        dp["unit"] = std::string(o.dp.unit_is_file ? "file" : "clip");
        dp["noise_draws"] = o.dp.noise_draws;
        dp["secret_noise"] = o.dp.noise_seed.has_value();
        if (!o.dp.prior.empty()) {
            json::Array prior;
            for (const privacy::AccountedPhase& phase : o.dp.prior) {
                prior.emplace_back(json::Array{json::Value(phase.sample_rate),
                                               json::Value(phase.noise_multiplier),
                                               json::Value(phase.steps)});
            }
            dp["prior"] = prior;
        }
        j["dp"] = dp;
    }
    return j;
}

json::Array doubles_to_json(const auto& values) {
    json::Array a;
    for (double v : values) a.emplace_back(v);
    return a;
}

Result<std::vector<double>> doubles_from_json(const json::Object& o, std::string_view key,
                                              size_t max) {
    SB_ASSIGN_OR_RETURN(const json::Array* a, json::get_array(o, key, max));
    std::vector<double> values;
    for (const json::Value& v : *a) {
        if (!v.is_number())
            return Status::corrupt("checkpoint: '" + std::string(key) + "' holds a non-number");
        values.push_back(v.as_double());
    }
    return values;
}

std::string adam_key(const at::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

// A uniform double in [0, 1) from 53 random bits.
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

json::Value history_to_json(const privacy::RdpAccountant& accountant) {
    json::Array phases;
    for (const privacy::AccountedPhase& phase : accountant.history()) {
        json::Object o;
        o["sample_rate"] = phase.sample_rate;
        o["noise_multiplier"] = phase.noise_multiplier;
        o["steps"] = phase.steps;
        phases.emplace_back(o);
    }
    return phases;
}

Result<std::vector<privacy::AccountedPhase>> history_from_json(const json::Object& s) {
    SB_ASSIGN_OR_RETURN(const json::Array* phases, json::get_array(s, "privacy", 1000));
    std::vector<privacy::AccountedPhase> history;
    for (const json::Value& v : *phases) {
        if (!v.is_object()) return Status::corrupt("checkpoint: a privacy phase is not an object");
        const json::Object& o = v.as_object();
        SB_RETURN_IF_ERROR(json::only_keys(o, {"sample_rate", "noise_multiplier", "steps"},
                                           "checkpoint privacy phase"));
        privacy::AccountedPhase phase;
        SB_ASSIGN_OR_RETURN(phase.sample_rate, json::get_double(o, "sample_rate"));
        SB_ASSIGN_OR_RETURN(phase.noise_multiplier, json::get_double(o, "noise_multiplier"));
        SB_ASSIGN_OR_RETURN(phase.steps, json::get_int(o, "steps", 0, int64_t{1} << 40));
        history.push_back(phase);
    }
    return history;
}

}  // namespace

Status DpOptions::validate() const {
    if (!enabled) return {};
    if (!(noise_multiplier > 0 && noise_multiplier <= 1e4)) {
        return Status::invalid_argument(
            "DP noise multiplier must be in (0, 1e4] (give --dp-noise or --dp-epsilon)");
    }
    if (!(clip_norm > 0 && clip_norm <= 1e6))
        return Status::invalid_argument("--dp-clip must be in (0, 1e6]");
    if (!(delta > 0 && delta < 1)) return Status::invalid_argument("--dp-delta must be in (0, 1)");
    if (!(max_epsilon >= 0)) return Status::invalid_argument("--dp-epsilon must be positive");
    if (noise_draws < 1 || noise_draws > 64)
        return Status::invalid_argument("--dp-noise-draws must be in [1, 64]");
    for (const privacy::AccountedPhase& phase : prior) {
        if (!(phase.sample_rate > 0 && phase.sample_rate <= 1) || !(phase.noise_multiplier > 0) ||
            phase.steps < 0) {
            return Status::invalid_argument("DP: a prior mechanism's phase is out of range");
        }
    }
    return {};
}

Status TrainerOptions::validate() const {
    if (batch < 1 || batch > 4096) return Status::invalid_argument("--batch must be in [1, 4096]");
    if (!(lr > 0 && lr < 1)) return Status::invalid_argument("--lr must be in (0, 1)");
    if (!(weight_decay >= 0 && weight_decay < 1)) {
        return Status::invalid_argument("weight decay must be in [0, 1)");
    }
    if (!(grad_clip > 0)) return Status::invalid_argument("gradient clip must be positive");
    if (!(ema_decay >= 0 && ema_decay < 1))
        return Status::invalid_argument("EMA decay must be in [0, 1)");
    if (!(cond_dropout >= 0 && cond_dropout <= 1)) {
        return Status::invalid_argument("condition dropout must be in [0, 1]");
    }
    if (!(velocity_weight >= 0)) return Status::invalid_argument("velocity weight must be >= 0");
    if (!(position_weight >= 0 && position_weight <= 100)) {
        return Status::invalid_argument("position weight must be in [0, 100]");
    }
    if (position_weight > 0 && dp.enabled) {
        return Status::invalid_argument(
            "the position loss is not available with DP-SGD (its per-unit gradients cover the "
            "feature loss only): drop --position-weight or the --dp-* options");
    }
    if (loss_window < 1 || loss_window > 1000)
        return Status::invalid_argument("loss window must be in [1, 1000]");
    if (lr_decay_steps < 0) return Status::invalid_argument("lr decay steps must be >= 0");
    if (!(style_dropout >= 0 && style_dropout <= 1)) {
        return Status::invalid_argument("style dropout must be in [0, 1]");
    }
    if (seed > (uint64_t{1} << 53)) return Status::invalid_argument("--seed must be at most 2^53");
    return dp.validate();
}

at::Tensor condition_keep_mask(int64_t batch, double drop_probability) {
    return torch::rand({batch}) >= drop_probability;
}

Trainer::Trainer(const model::DenoiserConfig& config, const TrainerOptions& options,
                 at::Tensor features, at::Tensor condition, std::vector<int64_t> clip_units,
                 std::optional<BodyPositions> positions, std::vector<int64_t> clip_styles)
    : config_(config),
      options_(options),
      features_(std::move(features)),
      condition_(std::move(condition)),
      positions_(std::move(positions)) {
    Status valid = options.validate();
    TORCH_CHECK(valid.ok(), valid.message());
    TORCH_CHECK(options.position_weight == 0 || positions_.has_value(),
                "a position weight needs the training set's BodyPositions");
    TORCH_CHECK(features_.dim() == 3 && features_.size(1) == config.frames &&
                    features_.size(2) == config.feature_dim && features_.size(0) >= 1,
                "training features must be [N, ", config.frames, ", ", config.feature_dim,
                "], got ", features_.sizes());
    TORCH_CHECK(condition_.dim() == 3 && condition_.size(0) == features_.size(0) &&
                    condition_.size(1) == config.frames &&
                    condition_.size(2) == config.condition_dim,
                "training condition must be [", features_.size(0), ", ", config.frames, ", ",
                config.condition_dim, "], got ", condition_.sizes());
    features_ = features_.to(torch::kFloat).contiguous();
    condition_ = condition_.to(torch::kFloat).contiguous();
    TORCH_CHECK((config.styles > 0) == !clip_styles.empty(),
                "a style-conditioned model needs each clip's style, and only it");
    if (!clip_styles.empty()) {
        TORCH_CHECK(static_cast<int64_t>(clip_styles.size()) == features_.size(0),
                    "clip_styles holds ", clip_styles.size(), " entries for ", features_.size(0),
                    " clips");
        for (int64_t s : clip_styles) {
            TORCH_CHECK(s >= 1 && s <= config.styles, "clip style ", s, " outside 1..",
                        config.styles);
        }
        TORCH_CHECK(!options.dp.enabled,
                    "DP-SGD trains models of one style or adapters, not a base (public data)");
        clip_styles_ = torch::tensor(clip_styles, torch::kLong);
    }
    fingerprint_ = fingerprint_of(features_, condition_);
    if (clip_styles_.defined()) {
        // The labels are training data too: resume refuses other labels.
        util::Sha256 sha;
        sha.update(fingerprint_);
        sha.update(std::string_view(static_cast<const char*>(clip_styles_.data_ptr()),
                                    clip_styles_.nbytes()));
        fingerprint_ = util::to_hex(sha.finish());
    }

    torch::manual_seed(options.seed);
    model_ = model::Denoiser(config);
    model_->train();
    std::vector<at::Tensor> params;
    for (const auto& item : model_->named_parameters(/*recurse=*/true)) {
        parameters_.emplace_back(item.key(), item.value());
    }
    std::sort(parameters_.begin(), parameters_.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& [name, p] : parameters_) {
        params.push_back(p);
        ema_.push_back(p.detach().clone());
    }
    optimizer_ = std::make_unique<torch::optim::AdamW>(
        params, torch::optim::AdamWOptions(options.lr).weight_decay(options.weight_decay));
    permutation_ = epoch_permutation(options.seed, epoch_, features_.size(0));

    if (options.dp.enabled) {
        const int64_t clips = features_.size(0);
        TORCH_CHECK(clip_units.empty() || static_cast<int64_t>(clip_units.size()) == clips,
                    "clip_units holds ", clip_units.size(), " entries for ", clips, " clips");
        std::map<int64_t, std::vector<int64_t>> units;
        for (int64_t i = 0; i < clips; ++i) {
            const bool by_file = options.dp.unit_is_file && !clip_units.empty();
            units[by_file ? clip_units[static_cast<size_t>(i)] : i].push_back(i);
        }
        for (auto& [unit, members] : units) unit_clips_.push_back(std::move(members));
        sample_rate_ = std::min(
            1.0, static_cast<double>(options.batch) / static_cast<double>(unit_clips_.size()));
        for (const privacy::AccountedPhase& phase : options.dp.prior)
            accountant_.step(phase.sample_rate, phase.noise_multiplier, phase.steps);
        // Seeded at each step (dp_noise_seed), never from the statistics' stream
        // (dp_statistics.cpp uses the seed itself).
        if (options.dp.noise_seed) noise_generator_ = at::make_generator<at::CPUGeneratorImpl>();
    }
}

void Trainer::set_learning_rate() {
    if (options_.lr_decay_steps <= 0) return;
    constexpr double kPi = 3.14159265358979323846;
    const double progress = std::min(
        1.0, static_cast<double>(steps_done_) / static_cast<double>(options_.lr_decay_steps));
    const double lr = options_.lr * (0.1 + 0.9 * 0.5 * (1.0 + std::cos(kPi * progress)));
    for (auto& group : optimizer_->param_groups()) {
        static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    }
}

std::optional<std::string> Trainer::budget_exhausted() const {
    if (!options_.dp.enabled || options_.dp.max_epsilon <= 0) return std::nullopt;
    const double next =
        accountant_.spent_after(sample_rate_, options_.dp.noise_multiplier, 1, options_.dp.delta)
            .epsilon;
    if (next <= options_.dp.max_epsilon) return std::nullopt;
    char reason[256];
    std::snprintf(
        reason, sizeof(reason),
        "step %lld would spend epsilon %.4g > the budget %.4g (delta %.3g): the run stops "
        "at epsilon %.4g",
        static_cast<long long>(steps_done_ + 1), next, options_.dp.max_epsilon, options_.dp.delta,
        privacy_spent().epsilon);
    return std::string(reason);
}

at::Tensor Trainer::next_batch_indices() {
    std::vector<int64_t> indices;
    indices.reserve(static_cast<size_t>(options_.batch));
    while (static_cast<int64_t>(indices.size()) < options_.batch) {
        if (position_ == static_cast<int64_t>(permutation_.size())) {
            ++epoch_;
            position_ = 0;
            permutation_ = epoch_permutation(options_.seed, epoch_, features_.size(0));
        }
        indices.push_back(permutation_[static_cast<size_t>(position_++)]);
    }
    return torch::tensor(indices, torch::kLong);
}

StepLoss Trainer::step() {
    if (options_.dp.enabled) return dp_step();
    at::Tensor indices = next_batch_indices();
    at::Tensor x0 = features_.index_select(0, indices);     // [B, T, F]
    at::Tensor cond = condition_.index_select(0, indices);  // [B, T, C]
    const int64_t batch = x0.size(0);
    at::Tensor t = torch::randint(0, schedule_.timesteps(), {batch}, torch::kLong);
    at::Tensor noise = torch::randn_like(x0);
    at::Tensor x_t = diffusion::q_sample(schedule_, x0, t, noise);
    at::Tensor keep = condition_keep_mask(batch, options_.cond_dropout);

    at::Tensor predicted;
    if (clip_styles_.defined()) {
        // Each clip's style row, the null style (row 0) with probability style_dropout.
        at::Tensor rows = clip_styles_.index_select(0, indices);
        rows = torch::where(torch::rand({batch}) < options_.style_dropout, torch::zeros_like(rows),
                            rows);
        model::StyleCondition style;
        style.embedding = model_->style_embeddings.index_select(0, rows);
        predicted = model_->forward_styled(x_t, t, cond, keep, style);
    } else {
        predicted = model_(x_t, t, cond, keep);
    }
    at::Tensor x0_loss = torch::mse_loss(predicted, x0);
    auto velocity = [](const at::Tensor& x) { return x.slice(1, 1) - x.slice(1, 0, -1); };
    at::Tensor velocity_loss = torch::mse_loss(velocity(predicted), velocity(x0));
    at::Tensor loss = x0_loss + options_.velocity_weight * velocity_loss;
    at::Tensor position_loss;
    if (options_.position_weight > 0) {
        at::Tensor target;
        {
            torch::NoGradGuard no_grad;
            target = (*positions_)(x0) / kPositionLossUnit;
        }
        const at::Tensor body = (*positions_)(predicted) / kPositionLossUnit;
        position_loss =
            torch::mse_loss(body, target) + torch::mse_loss(velocity(body), velocity(target));
        loss = loss + options_.position_weight * position_loss;
    }

    optimizer_->zero_grad();
    loss.backward();
    std::vector<at::Tensor> params;
    params.reserve(parameters_.size());
    for (const auto& [name, p] : parameters_) params.push_back(p);
    torch::nn::utils::clip_grad_norm_(params, options_.grad_clip);
    set_learning_rate();
    optimizer_->step();
    update_ema();
    ++steps_done_;

    StepLoss result{loss.item<double>(), x0_loss.item<double>(), velocity_loss.item<double>(),
                    position_loss.defined() ? position_loss.item<double>() : 0.0};
    record_loss(result);
    return result;
}

void Trainer::record_loss(const StepLoss& result) {
    if (static_cast<int>(first_losses_.size()) < options_.loss_window) {
        first_losses_.push_back(result.total);
    }
    last_losses_.push_back(result.total);
    if (static_cast<int>(last_losses_.size()) > options_.loss_window) last_losses_.pop_front();
}

StepLoss Trainer::dp_step() {
    const DpOptions& dp = options_.dp;
    // Poisson sampling of the units, then one clip per unit, from a generator of (seed, step).
    // With a secret noise seed the sample comes from it, not from the published --seed: the
    // accountant's amplification by sampling holds only if nobody can tell which units a step
    // used. Stateless per step, so --resume draws the same samples.
    const uint64_t sampling_seed =
        dp.noise_seed ? (*dp.noise_seed ^ 0x9E3779B97F4A7C15ull) : options_.seed;
    std::mt19937_64 rng(sampling_seed * 0xD1B54A32D192ED03ull + static_cast<uint64_t>(steps_done_) +
                        1);
    std::vector<int64_t> chosen;
    for (const std::vector<int64_t>& clips : unit_clips_) {
        const bool joins = uniform01(rng) < sample_rate_;
        const int64_t pick = clips[static_cast<size_t>(rng() % clips.size())];
        if (joins) chosen.push_back(pick);
    }
    const int64_t units = static_cast<int64_t>(chosen.size());
    const int64_t draws = dp.noise_draws;

    optimizer_->zero_grad();
    StepLoss result;
    std::vector<at::Tensor> params;
    params.reserve(parameters_.size());
    for (const auto& [name, p] : parameters_) params.push_back(p);
    if (units > 0) {
        // Rows: each chosen clip K times, unit-major ([U * K, T, F]).
        at::Tensor indices = torch::tensor(chosen, torch::kLong).repeat_interleave(draws);
        at::Tensor x0 = features_.index_select(0, indices);
        at::Tensor cond = condition_.index_select(0, indices);
        const int64_t rows = x0.size(0);
        at::Tensor t = torch::randint(0, schedule_.timesteps(), {rows}, torch::kLong);
        at::Tensor noise = torch::randn_like(x0);
        at::Tensor x_t = diffusion::q_sample(schedule_, x0, t, noise);
        at::Tensor keep = condition_keep_mask(rows, options_.cond_dropout);

        model::ActivationCapture capture;
        at::Tensor predicted;
        {
            model::CaptureScope scope(capture);
            predicted = model_(x_t, t, cond, keep);
        }
        auto velocity = [](const at::Tensor& x) { return x.slice(1, 1) - x.slice(1, 0, -1); };
        at::Tensor x0_rows = (predicted - x0).pow(2).mean(std::vector<int64_t>{1, 2});  // [rows]
        at::Tensor velocity_rows =
            (velocity(predicted) - velocity(x0)).pow(2).mean(std::vector<int64_t>{1, 2});  // [rows]
        at::Tensor unit_loss = (x0_rows + options_.velocity_weight * velocity_rows)
                                   .view({units, draws})
                                   .mean(1);  // [U]
        PerUnitGradients gradients(capture, unit_loss.sum(), units);
        TORCH_CHECK(gradients.parameters().size() == parameters_.size(),
                    "DP-SGD: the capture covers ", gradients.parameters().size(),
                    " of the model's ", parameters_.size(),
                    " parameters (a layer bypasses common/model/capture.h)");
        gradients.write_weighted_sum(clip_factors(gradients.norms(), dp.clip_norm));
        result = {unit_loss.mean().item<double>(), x0_rows.mean().item<double>(),
                  velocity_rows.mean().item<double>()};
    }
    if (noise_generator_) {
        std::lock_guard<std::mutex> lock(noise_generator_->mutex());
        noise_generator_->set_current_seed(dp_noise_seed(*dp.noise_seed, steps_done_));
    }
    {
        torch::NoGradGuard no_grad;
        const double expected_batch = sample_rate_ * static_cast<double>(unit_clips_.size());
        for (at::Tensor& p : params) {
            at::Tensor sum = p.grad().defined() ? p.grad() : torch::zeros_like(p);
            at::Tensor draw = noise_generator_
                                  ? at::randn(p.sizes(), *noise_generator_, p.options())
                                  : torch::randn_like(p);
            at::Tensor noisy = sum + draw * (dp.noise_multiplier * dp.clip_norm);
            p.mutable_grad() = noisy / expected_batch;
        }
    }
    optimizer_->step();
    accountant_.step(sample_rate_, dp.noise_multiplier);
    update_ema();
    ++steps_done_;
    record_loss(result);
    return result;
}

void Trainer::update_ema() {
    torch::NoGradGuard no_grad;
    // Warm-up: early weights are mostly noise, so the average starts short and lengthens.
    const double step = static_cast<double>(steps_done_);
    const double decay = std::min(options_.ema_decay, (1.0 + step) / (10.0 + step));
    for (size_t i = 0; i < ema_.size(); ++i) {
        ema_[i].mul_(decay).add_(parameters_[i].second.detach(), 1.0 - decay);
    }
}

double Trainer::first_loss() const {
    if (first_losses_.empty()) return 0;
    return std::accumulate(first_losses_.begin(), first_losses_.end(), 0.0) /
           static_cast<double>(first_losses_.size());
}

double Trainer::final_loss() const {
    if (last_losses_.empty()) return 0;
    return std::accumulate(last_losses_.begin(), last_losses_.end(), 0.0) /
           static_cast<double>(last_losses_.size());
}

bundle::TensorMap Trainer::ema_weights() const {
    bundle::TensorMap weights;
    for (size_t i = 0; i < ema_.size(); ++i) weights.emplace(parameters_[i].first, ema_[i]);
    return weights;
}

bundle::TensorMap Trainer::checkpoint_tensors() const {
    bundle::TensorMap tensors;
    auto& state = const_cast<torch::optim::AdamW&>(*optimizer_).state();
    for (size_t i = 0; i < parameters_.size(); ++i) {
        const auto& [name, p] = parameters_[i];
        tensors.emplace("model." + name, p.detach());
        tensors.emplace("ema." + name, ema_[i]);
        auto it = state.find(adam_key(p));
        if (it != state.end()) {
            auto& adam = static_cast<torch::optim::AdamWParamState&>(*it->second);
            tensors.emplace("adam." + name + ".exp_avg", adam.exp_avg());
            tensors.emplace("adam." + name + ".exp_avg_sq", adam.exp_avg_sq());
        }
    }
    at::Generator generator = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(generator.mutex());
    tensors.emplace("rng.state", generator.get_state());
    // Not the DP noise generator's: it is re-seeded from the secret seed and the step count.
    return tensors;
}

json::Value Trainer::checkpoint_state() const {
    json::Object s;
    s["version"] = kCheckpointVersion;
    s["architecture"] = model::to_json(config_);
    s["options"] = options_to_json(options_, clip_styles_.defined());
    s["data_fingerprint"] = fingerprint_;
    s["clips"] = features_.size(0);
    s["steps_done"] = steps_done_;
    s["epoch"] = epoch_;
    s["position"] = position_;
    s["first_losses"] = doubles_to_json(first_losses_);
    s["last_losses"] = doubles_to_json(last_losses_);
    if (options_.dp.enabled) s["privacy"] = history_to_json(accountant_);
    return s;
}

Status Trainer::restore(const bundle::TensorMap& tensors, const json::Value& state) {
    if (!state.is_object()) return Status::corrupt("checkpoint: state is not a JSON object");
    const json::Object& s = state.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        s,
        {"version", "architecture", "options", "data_fingerprint", "clips", "steps_done", "epoch",
         "position", "first_losses", "last_losses", "privacy"},
        "checkpoint state"));
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(s, "version", 0, 1000));
    if (version != kCheckpointVersion) {
        return Status::invalid_argument("checkpoint version " + std::to_string(version) +
                                        " is not supported (this build writes version " +
                                        std::to_string(kCheckpointVersion) + ")");
    }
    SB_ASSIGN_OR_RETURN(const json::Value* architecture, json::member(s, "architecture"));
    if (!(*architecture == model::to_json(config_))) {
        return Status::invalid_argument("checkpoint was trained with architecture " +
                                        json::dump(*architecture) + ", this run asks for " +
                                        json::dump(model::to_json(config_)) +
                                        " (use the same --preset, or a new --out)");
    }
    SB_ASSIGN_OR_RETURN(const json::Value* options, json::member(s, "options"));
    if (!(*options == options_to_json(options_, clip_styles_.defined()))) {
        return Status::invalid_argument(
            "checkpoint was trained with options " + json::dump(*options) + ", this run has " +
            json::dump(options_to_json(options_, clip_styles_.defined())) +
            " (resume with the same --batch, --seed and --lr)");
    }
    SB_ASSIGN_OR_RETURN(std::string fingerprint, json::get_string(s, "data_fingerprint", 64));
    if (fingerprint != fingerprint_) {
        return Status::invalid_argument(
            "the training data differ from the checkpoint's (fingerprint " + fingerprint_ + " vs " +
            fingerprint + "): resume with the same --data, or start a new --out");
    }
    SB_ASSIGN_OR_RETURN(int64_t steps_done, json::get_int(s, "steps_done", 0, int64_t{1} << 40));
    SB_ASSIGN_OR_RETURN(int64_t epoch, json::get_int(s, "epoch", 0, int64_t{1} << 40));
    SB_ASSIGN_OR_RETURN(int64_t position, json::get_int(s, "position", 0, features_.size(0)));
    const auto window = static_cast<size_t>(options_.loss_window);
    SB_ASSIGN_OR_RETURN(auto first_losses, doubles_from_json(s, "first_losses", window));
    SB_ASSIGN_OR_RETURN(auto last_losses, doubles_from_json(s, "last_losses", window));
    privacy::RdpAccountant accountant;
    if (options_.dp.enabled) {
        SB_ASSIGN_OR_RETURN(auto history, history_from_json(s));
        SB_RETURN_IF_ERROR(accountant.set_history(std::move(history)));
        int64_t prior_steps = 0;
        for (const privacy::AccountedPhase& phase : options_.dp.prior) prior_steps += phase.steps;
        if (accountant.steps() != steps_done + prior_steps) {
            return Status::corrupt("checkpoint: the privacy accountant holds " +
                                   std::to_string(accountant.steps()) + " steps, the run " +
                                   std::to_string(steps_done) + " and its statistics " +
                                   std::to_string(prior_steps));
        }
    }

    auto tensor = [&](const std::string& name, at::IntArrayRef shape) -> Result<at::Tensor> {
        auto it = tensors.find(name);
        if (it == tensors.end())
            return Status::corrupt("checkpoint: missing tensor '" + name + "'");
        if (it->second.scalar_type() != at::kFloat || it->second.sizes() != shape) {
            return Status::corrupt("checkpoint: tensor '" + name +
                                   "' has the wrong dtype or shape");
        }
        return it->second;
    };
    auto rng = tensors.find("rng.state");
    if (rng == tensors.end() || rng->second.scalar_type() != at::kByte) {
        return Status::corrupt("checkpoint: missing generator state 'rng.state'");
    }

    // Every tensor must be one of these: model and EMA weights of each parameter, Adam moments
    // of each parameter the optimizer has stepped, the generator state; and, in a checkpoint of
    // an older build, the DP noise generator's state, ignored (its noise now comes from the step's
    // seed; the next checkpoint written no longer holds it).
    size_t recognised = 1 + (noise_generator_ ? tensors.count("rng.dp_noise") : 0);
    for (const auto& [name, p] : parameters_) {
        recognised += 2 + 2 * tensors.count("adam." + name + ".exp_avg");
    }
    if (recognised != tensors.size()) {
        return Status::corrupt("checkpoint holds " + std::to_string(tensors.size()) +
                               " tensors, of which " + std::to_string(recognised) +
                               " belong to this model");
    }

    torch::NoGradGuard no_grad;
    auto& adam_state = optimizer_->state();
    adam_state.clear();
    for (size_t i = 0; i < parameters_.size(); ++i) {
        const auto& [name, p] = parameters_[i];
        SB_ASSIGN_OR_RETURN(at::Tensor weights, tensor("model." + name, p.sizes()));
        SB_ASSIGN_OR_RETURN(at::Tensor ema, tensor("ema." + name, p.sizes()));
        p.copy_(weights);
        ema_[i].copy_(ema);
        if (tensors.count("adam." + name + ".exp_avg")) {
            SB_ASSIGN_OR_RETURN(at::Tensor exp_avg, tensor("adam." + name + ".exp_avg", p.sizes()));
            SB_ASSIGN_OR_RETURN(at::Tensor exp_avg_sq,
                                tensor("adam." + name + ".exp_avg_sq", p.sizes()));
            auto adam = std::make_unique<torch::optim::AdamWParamState>();
            adam->step(steps_done);
            adam->exp_avg(exp_avg.clone());
            adam->exp_avg_sq(exp_avg_sq.clone());
            adam_state[adam_key(p)] = std::move(adam);
        }
    }
    at::Generator generator = at::detail::getDefaultCPUGenerator();
    {
        std::lock_guard<std::mutex> lock(generator.mutex());
        generator.set_state(rng->second);
    }
    steps_done_ = steps_done;
    epoch_ = epoch;
    position_ = position;
    permutation_ = epoch_permutation(options_.seed, epoch_, features_.size(0));
    first_losses_ = first_losses;
    last_losses_.assign(last_losses.begin(), last_losses.end());
    accountant_ = accountant;
    return {};
}

Result<std::filesystem::path> checkpoint_for_run(const std::filesystem::path& out, bool resume) {
    const std::filesystem::path checkpoint = out / kCheckpointFileName;
    std::error_code ec;
    const bool has_checkpoint = std::filesystem::exists(checkpoint, ec);
    if (resume && !has_checkpoint) {
        return Status::not_found(checkpoint.string() +
                                 ": no checkpoint to resume (drop --resume to start a new run)");
    }
    if (!resume &&
        (has_checkpoint || std::filesystem::exists(out / model::kManifestFileName, ec))) {
        return Status::already_exists(out.string() +
                                      " already holds a model or checkpoint: pass --resume to "
                                      "continue it, or choose another --out");
    }
    return checkpoint;
}

Status write_checkpoint_file(const std::filesystem::path& path, const bundle::TensorMap& tensors,
                             const json::Value& state) {
    std::map<std::string, std::string> metadata = {{"state", json::dump(state)}};
    // Weights, optimizer moments and generator state of a run on private data: the owner's.
    return bundle::save_tensors(path, tensors, metadata, util::FileAccess::kOwnerOnly);
}

Result<CheckpointFile> read_checkpoint_file(const std::filesystem::path& path) {
    bundle::SafetensorsLimits limits;
    limits.max_metadata_value_bytes = 1u << 16;
    SB_ASSIGN_OR_RETURN(std::string bytes,
                        util::read_file(path, 8 + limits.max_header_bytes + limits.max_data_bytes));
    auto header = bundle::parse_safetensors(bytes, limits);
    if (!header.ok()) return header.status().with_prefix(path.string());
    auto state_text = header->metadata.find("state");
    if (state_text == header->metadata.end()) {
        return Status::corrupt(path.string() + ": not a training checkpoint (no state)");
    }
    auto state = json::parse(state_text->second);
    if (!state.ok()) return state.status().with_prefix(path.string());
    auto tensors = bundle::deserialize_tensors(bytes, limits);
    if (!tensors.ok()) return tensors.status().with_prefix(path.string());
    return CheckpointFile{std::move(*tensors), std::move(*state)};
}

Status write_checkpoint(const std::filesystem::path& path, const Trainer& trainer) {
    return write_checkpoint_file(path, trainer.checkpoint_tensors(), trainer.checkpoint_state());
}

Status read_checkpoint(const std::filesystem::path& path, Trainer& trainer) {
    SB_ASSIGN_OR_RETURN(CheckpointFile file, read_checkpoint_file(path));
    return trainer.restore(file.tensors, file.state).with_prefix(path.string());
}

namespace {

Result<TrainingSet> standardized_set(const motion::Dataset& dataset,
                                     motion::Standardization standardization);

std::vector<int64_t> mirror_partners(const std::vector<motion::Clip>& clips) {
    std::map<std::tuple<std::string, int, bool>, int64_t> index;
    for (size_t i = 0; i < clips.size(); ++i) {
        index[{clips[i].file, clips[i].start_frame, clips[i].mirrored}] = static_cast<int64_t>(i);
    }
    std::vector<int64_t> partners(clips.size(), -1);
    for (size_t i = 0; i < clips.size(); ++i) {
        auto it = index.find({clips[i].file, clips[i].start_frame, !clips[i].mirrored});
        if (it != index.end()) partners[i] = it->second;
    }
    return partners;
}

}  // namespace

Result<TrainingSet> make_training_set(const motion::Dataset& dataset,
                                      const motion::Standardization& standardization) {
    SB_ASSIGN_OR_RETURN(TrainingSet set, standardized_set(dataset, standardization));
    set.fixed_standardization = true;
    return set;
}

Result<TrainingSet> load_training_set_for_base(const std::filesystem::path& data_dir,
                                               const motion::FeatureLayout& layout,
                                               const motion::Standardization& standardization,
                                               int64_t frames, int64_t stride, bool mirror) {
    motion::ClipOptions options;
    options.fps = layout.fps;
    options.frames = static_cast<int>(frames);
    options.stride = static_cast<int>(stride);
    options.mirror = mirror;
    options.features.contact_joints = layout.contact_joints;
    options.features.contact_speed = layout.contact_speed;
    options.features.contact_height = layout.contact_height;
    options.layout = layout;
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset, motion::load_clips(data_dir, options));
    SB_ASSIGN_OR_RETURN(TrainingSet set, standardized_set(dataset, standardization));
    set.fixed_standardization = true;
    return set;
}

Result<TrainingSet> make_training_set(const motion::Dataset& dataset,
                                      const DpStatisticsRequest* dp) {
    if (dataset.clips.empty()) return Status::invalid_argument("no training clips");
    std::map<std::string, int64_t> file_index;
    std::vector<int64_t> clip_files;
    for (const motion::Clip& clip : dataset.clips) {
        auto [it, added] = file_index.emplace(clip.file, static_cast<int64_t>(file_index.size()));
        clip_files.push_back(it->second);
    }
    motion::Standardization standardization;
    std::optional<DpStatistics> dp_statistics;
    if (dp) {
        std::vector<int64_t> units = clip_files;
        if (!dp->unit_is_file) std::iota(units.begin(), units.end(), int64_t{0});
        SB_ASSIGN_OR_RETURN(dp_statistics, dp_standardization(dataset.clips, units, dataset.layout,
                                                              dp->options, dp->noise_seed));
        standardization = dp_statistics->standardization;
    } else {
        SB_ASSIGN_OR_RETURN(standardization,
                            motion::compute_standardization(dataset.clips, dataset.layout));
    }
    SB_ASSIGN_OR_RETURN(TrainingSet set, standardized_set(dataset, std::move(standardization)));
    set.dp_statistics = std::move(dp_statistics);
    return set;
}

namespace {

Result<TrainingSet> standardized_set(const motion::Dataset& dataset,
                                     motion::Standardization standardization) {
    if (dataset.clips.empty()) return Status::invalid_argument("no training clips");
    std::map<std::string, int64_t> file_index;
    std::vector<int64_t> clip_files;
    for (const motion::Clip& clip : dataset.clips) {
        auto [it, added] = file_index.emplace(clip.file, static_cast<int64_t>(file_index.size()));
        clip_files.push_back(it->second);
    }
    const int64_t clips = static_cast<int64_t>(dataset.clips.size());
    const int64_t f = dataset.layout.feature_dim(), c = dataset.layout.condition_dim();
    const int64_t frames = static_cast<int64_t>(dataset.clips[0].features.size()) / f;
    TrainingSet set;
    set.features = torch::empty({clips, frames, f}, torch::kFloat);
    set.condition = torch::empty({clips, frames, c}, torch::kFloat);
    for (int64_t i = 0; i < clips; ++i) {
        std::vector<float> features = dataset.clips[static_cast<size_t>(i)].features;
        std::vector<float> condition = dataset.clips[static_cast<size_t>(i)].condition;
        if (static_cast<int64_t>(features.size()) != frames * f ||
            static_cast<int64_t>(condition.size()) != frames * c) {
            return Status::invalid_argument("clip " + std::to_string(i) + " of " +
                                            dataset.clips[static_cast<size_t>(i)].file +
                                            " has an unexpected size");
        }
        standardization.standardize_features(features);
        standardization.standardize_condition(condition);
        std::memcpy(set.features[i].data_ptr<float>(), features.data(), features.size() * 4);
        std::memcpy(set.condition[i].data_ptr<float>(), condition.data(), condition.size() * 4);
    }
    set.layout = dataset.layout;
    set.standardization = std::move(standardization);
    for (const auto& file : dataset.files) set.files += file.clips > 0 ? 1 : 0;
    set.clip_files = std::move(clip_files);
    set.clip_partners = mirror_partners(dataset.clips);
    return set;
}

}  // namespace

Result<TrainingSet> load_training_set(const std::filesystem::path& data_dir, int64_t frames,
                                      int64_t stride, const DpStatisticsRequest* dp, bool mirror) {
    motion::ClipOptions options;
    options.frames = static_cast<int>(frames);
    options.stride = static_cast<int>(stride);
    options.mirror = mirror;
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset, motion::load_clips(data_dir, options));
    return make_training_set(dataset, dp);
}

}  // namespace sb::site
