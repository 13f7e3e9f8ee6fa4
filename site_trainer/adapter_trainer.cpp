#include "site_trainer/adapter_trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <numeric>
#include <random>

#include "common/model/model_dir.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "site_trainer/dp_sgd.h"

namespace sb::site {

namespace {

// The adapter's tensors in training order (model::adapter_tensors names): each kind's tensors
// are a prefix of this list.
const char* const kParameterNames[] = {"style_embedding", "film_scale", "film_shift", "ff_down",
                                       "ff_up",           "out_down",   "out_up"};

// The style that tensors in kParameterNames' order give the base.
model::StyleCondition style_of(const std::vector<at::Tensor>& t) {
    model::StyleCondition style;
    style.embedding = t.at(0);
    if (t.size() >= 3) {
        style.film_scale = t[1];
        style.film_shift = t[2];
    }
    if (t.size() >= 7) {
        style.ff_down = t[3];
        style.ff_up = t[4];
        style.out_down = t[5];
        style.out_up = t[6];
    }
    return style;
}

constexpr int64_t kAdapterCheckpointVersion = 1;

// A uniform double in [0, 1) from 53 random bits.
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

std::vector<int64_t> epoch_permutation(uint64_t seed, int64_t epoch, int64_t clips) {
    std::vector<int64_t> order(static_cast<size_t>(clips));
    std::iota(order.begin(), order.end(), 0);
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(epoch) + 1);
    for (size_t i = order.size(); i > 1; --i) {
        std::swap(order[i - 1], order[static_cast<size_t>(rng() % i)]);
    }
    return order;
}

// A generator for one step of one secret stream: stateless, so resume draws the same.
uint64_t step_seed(uint64_t secret, uint64_t stream, int64_t step) {
    uint64_t x = secret ^ (stream * 0x9E3779B97F4A7C15ull) ^
                 (static_cast<uint64_t>(step) * 0xD1B54A32D192ED03ull + 1);
    // splitmix64 finalizer: neighbouring steps give unrelated seeds.
    x ^= x >> 30;
    x *= 0xBF58476D1CE4E5B9ull;
    x ^= x >> 27;
    x *= 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

at::Tensor velocity(const at::Tensor& x) { return x.slice(1, 1) - x.slice(1, 0, -1); }

json::Value options_to_json(const AdapterTrainerOptions& o) {
    json::Object j;
    j["kind"] = std::string(model::adapter_kind_name(o.kind));
    j["batch"] = o.batch;
    j["lr"] = o.lr;
    j["grad_clip"] = o.grad_clip;
    j["ema_decay"] = o.ema_decay;
    j["cond_dropout"] = o.cond_dropout;
    j["velocity_weight"] = o.velocity_weight;
    j["position_weight"] = o.position_weight;
    j["seed"] = static_cast<int64_t>(o.seed);
    j["loss_window"] = o.loss_window;
    if (o.dp.enabled) {
        json::Object dp;
        dp["noise_multiplier"] = o.dp.noise_multiplier;
        dp["clip_norm"] = o.dp.clip_norm;
        dp["delta"] = o.dp.delta;
        dp["max_epsilon"] = o.dp.max_epsilon;
        dp["noise_draws"] = o.dp.noise_draws;
        dp["unit_clips"] = o.unit_clips;
        json::Array prior;
        for (const privacy::AccountedPhase& phase : o.dp.prior) {
            prior.emplace_back(json::Array{json::Value(phase.sample_rate),
                                           json::Value(phase.noise_multiplier),
                                           json::Value(phase.steps)});
        }
        dp["prior"] = prior;
        j["dp"] = dp;
    }
    return j;
}

std::string fingerprint_of(const AdapterData& data) {
    util::Sha256 sha;
    for (const at::Tensor& t : {data.features, data.condition}) {
        at::Tensor c = t.contiguous();
        for (int64_t s : c.sizes()) sha.update(std::to_string(s) + ",");
        sha.update(std::string_view(static_cast<const char*>(c.data_ptr()), c.nbytes()));
    }
    for (const auto* v : {&data.clip_files, &data.partners}) {
        sha.update(std::string_view(reinterpret_cast<const char*>(v->data()), v->size() * 8));
    }
    return util::to_hex(sha.finish());
}

std::string adam_key(const at::Tensor& p) { return c10::guts::to_string(p.unsafeGetTensorImpl()); }

}  // namespace

Status AdapterTrainerOptions::validate() const {
    if (batch < 1 || batch > 4096) return Status::invalid_argument("--batch must be in [1, 4096]");
    if (!(lr > 0 && lr < 1)) return Status::invalid_argument("--lr must be in (0, 1)");
    if (!(grad_clip > 0)) return Status::invalid_argument("gradient clip must be positive");
    if (!(ema_decay >= 0 && ema_decay < 1))
        return Status::invalid_argument("EMA decay must be in [0, 1)");
    if (!(cond_dropout >= 0 && cond_dropout <= 1))
        return Status::invalid_argument("condition dropout must be in [0, 1]");
    if (!(velocity_weight >= 0)) return Status::invalid_argument("velocity weight must be >= 0");
    if (!(position_weight >= 0 && position_weight <= 100))
        return Status::invalid_argument("position weight must be in [0, 100]");
    if (loss_window < 1 || loss_window > 1000)
        return Status::invalid_argument("loss window must be in [1, 1000]");
    if (unit_clips < 1 || unit_clips > 64)
        return Status::invalid_argument("--dp-unit-clips must be in [1, 64]");
    if (seed > (uint64_t{1} << 53)) return Status::invalid_argument("--seed must be at most 2^53");
    if (dp.enabled && !dp.unit_is_file) {
        return Status::invalid_argument(
            "an adapter's DP unit is the file (a recording session); --dp-unit clip is not "
            "offered for adapters");
    }
    return dp.validate();
}

AdapterTrainer::AdapterTrainer(model::Denoiser base, const model::StyleCondition& init,
                               const AdapterTrainerOptions& options, AdapterData data,
                               std::optional<BodyPositions> positions)
    : base_(std::move(base)),
      options_(options),
      data_(std::move(data)),
      positions_(std::move(positions)) {
    Status valid = options.validate();
    TORCH_CHECK(valid.ok(), valid.message());
    const model::DenoiserConfig& config = base_->config();
    TORCH_CHECK(config.styles > 0, "an adapter needs a style-conditioned base");
    TORCH_CHECK(options.position_weight == 0 || positions_.has_value(),
                "a position weight needs the training set's BodyPositions");
    TORCH_CHECK(data_.features.dim() == 3 && data_.features.size(1) == config.frames &&
                    data_.features.size(2) == config.feature_dim && data_.features.size(0) >= 1,
                "adapter features must be [N, ", config.frames, ", ", config.feature_dim, "], got ",
                data_.features.sizes());
    const int64_t clips = data_.features.size(0);
    TORCH_CHECK(data_.condition.dim() == 3 && data_.condition.size(0) == clips &&
                    data_.condition.size(1) == config.frames &&
                    data_.condition.size(2) == config.condition_dim,
                "adapter condition must be [", clips, ", ", config.frames, ", ",
                config.condition_dim, "], got ", data_.condition.sizes());
    TORCH_CHECK(static_cast<int64_t>(data_.clip_files.size()) == clips &&
                    static_cast<int64_t>(data_.partners.size()) == clips,
                "adapter data: clip_files and partners must hold one entry per clip");
    data_.features = data_.features.to(torch::kFloat).contiguous();
    data_.condition = data_.condition.to(torch::kFloat).contiguous();
    fingerprint_ = fingerprint_of(data_);
    base_->eval();
    model::freeze(*base_);

    TORCH_CHECK(
        init.embedding.defined() && init.embedding.sizes() == at::IntArrayRef({1, config.d_model}),
        "adapter init: expected a style embedding [1, ", config.d_model, "]");
    torch::manual_seed(options.seed);
    const auto shapes = model::adapter_tensors(config, options.kind);
    for (const char* name : kParameterNames) {
        auto it = shapes.find(name);
        if (it == shapes.end()) break;
        std::vector<int64_t> shape = it->second;
        shape.insert(shape.begin(), 1);
        at::Tensor value;
        if (std::strcmp(name, "style_embedding") == 0) {
            value = init.embedding.detach().clone();
        } else if (std::strcmp(name, "ff_down") == 0 || std::strcmp(name, "out_down") == 0) {
            // LoRA's start: "down" random at the scale of a unit-variance input's projection,
            // "up" 0, so the update starts at 0 and both factors get gradients after one step.
            value = torch::randn(shape) / std::sqrt(static_cast<double>(shape.back()));
        } else {
            value = torch::zeros(shape);
        }
        params_.push_back(value.set_requires_grad(true));
    }
    TORCH_CHECK(params_.size() == shapes.size(), "adapter: tensors out of kParameterNames' order");
    for (const at::Tensor& p : params_) ema_.push_back(p.detach().clone());
    optimizer_ =
        std::make_unique<torch::optim::Adam>(params_, torch::optim::AdamOptions(options.lr));
    permutation_ = epoch_permutation(options.seed, epoch_, clips);

    if (options.dp.enabled) {
        std::map<int64_t, std::vector<int64_t>> units;
        for (int64_t i = 0; i < clips; ++i) {
            const int64_t partner = data_.partners[static_cast<size_t>(i)];
            // A unit's clips are drawn among the originals; each brings its mirror image.
            if (partner >= 0 && partner < i) continue;
            units[data_.clip_files[static_cast<size_t>(i)]].push_back(i);
        }
        for (auto& [unit, members] : units) unit_clips_.push_back(std::move(members));
        sample_rate_ = std::min(
            1.0, static_cast<double>(options.batch) / static_cast<double>(unit_clips_.size()));
        for (const privacy::AccountedPhase& phase : options.dp.prior)
            accountant_.step(phase.sample_rate, phase.noise_multiplier, phase.steps);
    }
}

std::vector<at::Tensor> AdapterTrainer::parameters() const { return params_; }

std::optional<std::string> AdapterTrainer::budget_exhausted() const {
    if (!options_.dp.enabled || options_.dp.max_epsilon <= 0) return std::nullopt;
    const double next =
        accountant_.spent_after(sample_rate_, options_.dp.noise_multiplier, 1, options_.dp.delta)
            .epsilon;
    if (next <= options_.dp.max_epsilon) return std::nullopt;
    return "step " + std::to_string(steps_done_ + 1) + " would spend epsilon " +
           std::to_string(next) + " > the budget " + std::to_string(options_.dp.max_epsilon);
}

at::Tensor AdapterTrainer::row_losses(const at::Tensor& indices, const at::Tensor& t,
                                      const at::Tensor& noise, const at::Tensor& keep,
                                      const model::StyleCondition& style, StepLoss& summary) {
    at::Tensor x0 = data_.features.index_select(0, indices);     // [R, T, F]
    at::Tensor cond = data_.condition.index_select(0, indices);  // [R, T, C]
    TORCH_CHECK(t.dim() == 1 && t.size(0) == x0.size(0) && noise.sizes() == x0.sizes() &&
                    keep.dim() == 1 && keep.size(0) == x0.size(0),
                "adapter loss: t [R], noise [R, T, F] and keep [R] for ", x0.sizes());
    at::Tensor x_t = diffusion::q_sample(schedule_, x0, t, noise);
    at::Tensor predicted = base_->forward_styled(x_t, t, cond, keep, style);
    at::Tensor x0_rows = (predicted - x0).pow(2).mean(std::vector<int64_t>{1, 2});  // [R]
    at::Tensor velocity_rows =
        (velocity(predicted) - velocity(x0)).pow(2).mean(std::vector<int64_t>{1, 2});
    at::Tensor loss = x0_rows + options_.velocity_weight * velocity_rows;
    summary.x0 = x0_rows.mean().item<double>();
    summary.velocity = velocity_rows.mean().item<double>();
    if (options_.position_weight > 0) {
        at::Tensor target;
        {
            torch::NoGradGuard no_grad;
            target = (*positions_)(x0) / kPositionLossUnit;  // [R, T, J, 3]
        }
        const at::Tensor body = (*positions_)(predicted) / kPositionLossUnit;
        at::Tensor position_rows =
            (body - target).pow(2).mean(std::vector<int64_t>{1, 2, 3}) +
            (velocity(body) - velocity(target)).pow(2).mean(std::vector<int64_t>{1, 2, 3});
        loss = loss + options_.position_weight * position_rows;
        summary.position = position_rows.mean().item<double>();
    }
    return loss;
}

StepLoss AdapterTrainer::step() {
    StepLoss loss = options_.dp.enabled ? dp_step() : plain_step();
    if (static_cast<int>(first_losses_.size()) < options_.loss_window) {
        first_losses_.push_back(loss.total);
    }
    last_losses_.push_back(loss.total);
    if (static_cast<int>(last_losses_.size()) > options_.loss_window) last_losses_.pop_front();
    return loss;
}

StepLoss AdapterTrainer::plain_step() {
    std::vector<int64_t> indices;
    while (static_cast<int64_t>(indices.size()) < options_.batch) {
        if (position_ == static_cast<int64_t>(permutation_.size())) {
            ++epoch_;
            position_ = 0;
            permutation_ = epoch_permutation(options_.seed, epoch_, data_.features.size(0));
        }
        indices.push_back(permutation_[static_cast<size_t>(position_++)]);
    }
    StepLoss result;
    const int64_t rows = static_cast<int64_t>(indices.size());
    at::Tensor t = torch::randint(0, schedule_.timesteps(), {rows}, torch::kLong);
    at::Tensor noise = torch::randn({rows, data_.features.size(1), data_.features.size(2)});
    at::Tensor keep = condition_keep_mask(rows, options_.cond_dropout);
    const model::StyleCondition style = style_of(params_);
    at::Tensor loss =
        row_losses(torch::tensor(indices, torch::kLong), t, noise, keep, style, result).mean();
    optimizer_->zero_grad();
    loss.backward();
    std::vector<at::Tensor> params = parameters();
    torch::nn::utils::clip_grad_norm_(params, options_.grad_clip);
    optimizer_->step();
    update_ema();
    ++steps_done_;
    result.total = loss.item<double>();
    return result;
}

StepLoss AdapterTrainer::dp_step() {
    const DpOptions& dp = options_.dp;
    const uint64_t secret = dp.noise_seed ? *dp.noise_seed : options_.seed;
    std::mt19937_64 rng(step_seed(secret, /*stream=*/1, steps_done_));
    // Rows: per joining unit, unit_clips clips (and their mirror images), each K times.
    std::vector<int64_t> rows;
    int64_t units = 0;
    for (const std::vector<int64_t>& clips : unit_clips_) {
        const bool joins = uniform01(rng) < sample_rate_;
        std::vector<int64_t> picks;
        for (int64_t i = 0; i < options_.unit_clips; ++i) {
            picks.push_back(clips[static_cast<size_t>(rng() % clips.size())]);
        }
        if (!joins) continue;
        ++units;
        for (int64_t clip : picks) {
            for (int64_t k = 0; k < dp.noise_draws; ++k) rows.push_back(clip);
            const int64_t partner = data_.partners[static_cast<size_t>(clip)];
            if (partner >= 0) {
                for (int64_t k = 0; k < dp.noise_draws; ++k) rows.push_back(partner);
            }
        }
    }
    std::vector<at::Tensor> params = parameters();
    int64_t total = 0;
    for (const at::Tensor& p : params) total += p.numel();
    at::Tensor clipped_sum = torch::zeros({total});
    StepLoss result;
    if (units > 0) {
        const auto n = static_cast<int64_t>(rows.size());
        at::Tensor t = torch::randint(0, schedule_.timesteps(), {n}, torch::kLong);
        at::Tensor noise = torch::randn({n, data_.features.size(1), data_.features.size(2)});
        at::Tensor keep = condition_keep_mask(n, options_.cond_dropout);
        at::Tensor per_unit_gradient =
            unit_gradients(torch::tensor(rows, torch::kLong), t, noise, keep, units, &result);
        at::Tensor norms = per_unit_gradient.to(torch::kDouble).norm(2, /*dim=*/{1});
        at::Tensor factors = clip_factors(norms, dp.clip_norm);  // [U]
        // Local diagnostics for choosing the clip (never published).
        last_median_norm_ = norms.median().item<double>();
        last_clipped_share_ = (norms > dp.clip_norm).to(torch::kDouble).mean().item<double>();
        clipped_sum = (per_unit_gradient * factors.unsqueeze(1)).sum(0);
    }
    {
        torch::NoGradGuard no_grad;
        at::Generator noise_rng =
            at::make_generator<at::CPUGeneratorImpl>(step_seed(secret, /*stream=*/2, steps_done_));
        at::Tensor noise = at::randn({total}, noise_rng, torch::TensorOptions(torch::kFloat));
        const double expected_batch = sample_rate_ * static_cast<double>(unit_clips_.size());
        at::Tensor gradient =
            (clipped_sum + noise * (dp.noise_multiplier * dp.clip_norm)) / expected_batch;
        int64_t offset = 0;
        for (at::Tensor& p : params) {
            p.mutable_grad() = gradient.narrow(0, offset, p.numel()).view(p.sizes()).clone();
            offset += p.numel();
        }
    }
    optimizer_->step();
    accountant_.step(sample_rate_, dp.noise_multiplier);
    update_ema();
    ++steps_done_;
    return result;
}

at::Tensor AdapterTrainer::unit_gradients(const at::Tensor& indices, const at::Tensor& t,
                                          const at::Tensor& noise, const at::Tensor& keep,
                                          int64_t units, StepLoss* summary) {
    const int64_t n = indices.size(0);
    TORCH_CHECK(units >= 1 && n % units == 0, "unit gradients: ", n, " rows do not split into ",
                units, " units");
    const int64_t per_unit = n / units;
    // Every row its own copy of the adapter: its gradient is that row's gradient.
    std::vector<at::Tensor> copies;
    for (const at::Tensor& p : parameters()) {
        std::vector<int64_t> shape = p.sizes().vec();
        shape[0] = n;
        copies.push_back(p.detach().expand(shape).clone().set_requires_grad(true));
    }
    const model::StyleCondition style = style_of(copies);
    StepLoss local;
    at::Tensor row_loss = row_losses(indices, t, noise, keep, style, local);
    at::Tensor unit_loss = row_loss.view({units, per_unit}).mean(1);  // [U]
    unit_loss.sum().backward();
    std::vector<at::Tensor> parts;
    for (const at::Tensor& copy : copies) {
        parts.push_back(copy.grad().reshape({units, per_unit, -1}).sum(1));  // [U, P_i]
    }
    if (summary) {
        *summary = local;
        summary->total = unit_loss.mean().item<double>();
    }
    return torch::cat(parts, /*dim=*/1);
}

at::Tensor AdapterTrainer::mean_loss(const at::Tensor& indices, const at::Tensor& t,
                                     const at::Tensor& noise, const at::Tensor& keep) {
    StepLoss summary;
    const model::StyleCondition style = style_of(params_);
    return row_losses(indices, t, noise, keep, style, summary).mean();
}

void AdapterTrainer::update_ema() {
    torch::NoGradGuard no_grad;
    const double step = static_cast<double>(steps_done_);
    const double decay = std::min(options_.ema_decay, (1.0 + step) / (10.0 + step));
    std::vector<at::Tensor> params = parameters();
    for (size_t i = 0; i < ema_.size(); ++i) {
        ema_[i].mul_(decay).add_(params[i].detach(), 1.0 - decay);
    }
}

double AdapterTrainer::first_loss() const {
    if (first_losses_.empty()) return 0;
    return std::accumulate(first_losses_.begin(), first_losses_.end(), 0.0) /
           static_cast<double>(first_losses_.size());
}

double AdapterTrainer::final_loss() const {
    if (last_losses_.empty()) return 0;
    return std::accumulate(last_losses_.begin(), last_losses_.end(), 0.0) /
           static_cast<double>(last_losses_.size());
}

model::StyleCondition AdapterTrainer::ema_style() const {
    std::vector<at::Tensor> copies;
    for (const at::Tensor& e : ema_) copies.push_back(e.clone());
    return style_of(copies);
}

bundle::TensorMap AdapterTrainer::ema_tensors() const {
    return model::adapter_tensor_map(ema_style());
}

namespace {}  // namespace

bundle::TensorMap AdapterTrainer::checkpoint_tensors() const {
    bundle::TensorMap tensors;
    auto& state = const_cast<torch::optim::Adam&>(*optimizer_).state();
    std::vector<at::Tensor> params = parameters();
    for (size_t i = 0; i < params.size(); ++i) {
        const std::string name = kParameterNames[i];
        tensors.emplace("adapter." + name, params[i].detach());
        tensors.emplace("ema." + name, ema_[i]);
        auto it = state.find(adam_key(params[i]));
        if (it != state.end()) {
            auto& adam = static_cast<torch::optim::AdamParamState&>(*it->second);
            tensors.emplace("adam." + name + ".exp_avg", adam.exp_avg());
            tensors.emplace("adam." + name + ".exp_avg_sq", adam.exp_avg_sq());
        }
    }
    at::Generator generator = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(generator.mutex());
    tensors.emplace("rng.state", generator.get_state());
    return tensors;
}

json::Value AdapterTrainer::checkpoint_state() const {
    json::Object s;
    s["version"] = kAdapterCheckpointVersion;
    s["kind"] = std::string("adapter");
    s["options"] = options_to_json(options_);
    s["data_fingerprint"] = fingerprint_;
    s["steps_done"] = steps_done_;
    s["epoch"] = epoch_;
    s["position"] = position_;
    json::Array first, last;
    for (double v : first_losses_) first.emplace_back(v);
    for (double v : last_losses_) last.emplace_back(v);
    s["first_losses"] = first;
    s["last_losses"] = last;
    json::Array phases;
    for (const privacy::AccountedPhase& phase : accountant_.history()) {
        phases.emplace_back(json::Array{json::Value(phase.sample_rate),
                                        json::Value(phase.noise_multiplier),
                                        json::Value(phase.steps)});
    }
    s["privacy"] = phases;
    return s;
}

Status AdapterTrainer::restore(const bundle::TensorMap& tensors, const json::Value& state) {
    if (!state.is_object()) return Status::corrupt("checkpoint: state is not a JSON object");
    const json::Object& s = state.as_object();
    SB_RETURN_IF_ERROR(
        json::only_keys(s,
                        {"version", "kind", "options", "data_fingerprint", "steps_done", "epoch",
                         "position", "first_losses", "last_losses", "privacy"},
                        "adapter checkpoint state"));
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(s, "version", 0, 1000));
    SB_ASSIGN_OR_RETURN(std::string kind, json::get_string(s, "kind", 16));
    if (version != kAdapterCheckpointVersion || kind != "adapter") {
        return Status::invalid_argument("not an adapter checkpoint of this build (version " +
                                        std::to_string(version) + "): start a new --out");
    }
    SB_ASSIGN_OR_RETURN(const json::Value* options, json::member(s, "options"));
    if (!(*options == options_to_json(options_))) {
        return Status::invalid_argument(
            "checkpoint was trained with options " + json::dump(*options) + ", this run has " +
            json::dump(options_to_json(options_)) + " (resume with the same options)");
    }
    SB_ASSIGN_OR_RETURN(std::string fingerprint, json::get_string(s, "data_fingerprint", 64));
    if (fingerprint != fingerprint_) {
        return Status::invalid_argument(
            "the training data differ from the checkpoint's: resume with the same --data and "
            "--base, or start a new --out");
    }
    SB_ASSIGN_OR_RETURN(int64_t steps_done, json::get_int(s, "steps_done", 0, int64_t{1} << 40));
    SB_ASSIGN_OR_RETURN(int64_t epoch, json::get_int(s, "epoch", 0, int64_t{1} << 40));
    SB_ASSIGN_OR_RETURN(int64_t position, json::get_int(s, "position", 0, data_.features.size(0)));
    auto doubles = [&](std::string_view key) -> Result<std::vector<double>> {
        SB_ASSIGN_OR_RETURN(const json::Array* a,
                            json::get_array(s, key, static_cast<size_t>(options_.loss_window)));
        std::vector<double> values;
        for (const json::Value& v : *a) {
            if (!v.is_number()) return Status::corrupt("checkpoint: a loss is not a number");
            values.push_back(v.as_double());
        }
        return values;
    };
    SB_ASSIGN_OR_RETURN(std::vector<double> first_losses, doubles("first_losses"));
    SB_ASSIGN_OR_RETURN(std::vector<double> last_losses, doubles("last_losses"));
    SB_ASSIGN_OR_RETURN(const json::Array* phases, json::get_array(s, "privacy", 1000));
    std::vector<privacy::AccountedPhase> history;
    for (const json::Value& v : *phases) {
        if (!v.is_array() || v.as_array().size() != 3 || !v.as_array()[0].is_number() ||
            !v.as_array()[1].is_number() || !v.as_array()[2].is_int()) {
            return Status::corrupt("checkpoint: a privacy phase is not [q, sigma, steps]");
        }
        history.push_back(
            {v.as_array()[0].as_double(), v.as_array()[1].as_double(), v.as_array()[2].as_int()});
    }
    privacy::RdpAccountant accountant;
    SB_RETURN_IF_ERROR(accountant.set_history(std::move(history)));
    if (options_.dp.enabled) {
        int64_t prior_steps = 0;
        for (const privacy::AccountedPhase& phase : options_.dp.prior) prior_steps += phase.steps;
        if (accountant.steps() != steps_done + prior_steps) {
            return Status::corrupt("checkpoint: the privacy accountant disagrees with its steps");
        }
    }
    auto rng = tensors.find("rng.state");
    if (rng == tensors.end() || rng->second.scalar_type() != at::kByte) {
        return Status::corrupt("checkpoint: missing generator state 'rng.state'");
    }
    std::vector<at::Tensor> params = parameters();
    size_t recognised = 1;
    for (size_t i = 0; i < params.size(); ++i) {
        recognised += 2 + 2 * tensors.count("adam." + std::string(kParameterNames[i]) + ".exp_avg");
    }
    if (recognised != tensors.size()) {
        return Status::corrupt("checkpoint holds " + std::to_string(tensors.size()) +
                               " tensors, of which " + std::to_string(recognised) +
                               " belong to this adapter");
    }
    auto tensor = [&](const std::string& name, at::IntArrayRef shape) -> Result<at::Tensor> {
        auto it = tensors.find(name);
        if (it == tensors.end()) return Status::corrupt("checkpoint: missing '" + name + "'");
        if (it->second.scalar_type() != at::kFloat || it->second.sizes() != shape) {
            return Status::corrupt("checkpoint: '" + name + "' has the wrong dtype or shape");
        }
        return it->second;
    };
    torch::NoGradGuard no_grad;
    auto& adam_state = optimizer_->state();
    adam_state.clear();
    for (size_t i = 0; i < params.size(); ++i) {
        const std::string name = kParameterNames[i];
        SB_ASSIGN_OR_RETURN(at::Tensor value, tensor("adapter." + name, params[i].sizes()));
        SB_ASSIGN_OR_RETURN(at::Tensor ema, tensor("ema." + name, params[i].sizes()));
        params[i].copy_(value);
        ema_[i].copy_(ema);
        if (tensors.count("adam." + name + ".exp_avg")) {
            SB_ASSIGN_OR_RETURN(at::Tensor m,
                                tensor("adam." + name + ".exp_avg", params[i].sizes()));
            SB_ASSIGN_OR_RETURN(at::Tensor v,
                                tensor("adam." + name + ".exp_avg_sq", params[i].sizes()));
            auto adam = std::make_unique<torch::optim::AdamParamState>();
            adam->step(steps_done);
            adam->exp_avg(m.clone());
            adam->exp_avg_sq(v.clone());
            adam_state[adam_key(params[i])] = std::move(adam);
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
    permutation_ = epoch_permutation(options_.seed, epoch_, data_.features.size(0));
    first_losses_ = first_losses;
    last_losses_.assign(last_losses.begin(), last_losses.end());
    accountant_ = accountant;
    return {};
}

Status write_adapter_checkpoint(const std::filesystem::path& path, const AdapterTrainer& trainer) {
    return write_checkpoint_file(path, trainer.checkpoint_tensors(), trainer.checkpoint_state());
}

Status read_adapter_checkpoint(const std::filesystem::path& path, AdapterTrainer& trainer) {
    SB_ASSIGN_OR_RETURN(CheckpointFile file, read_checkpoint_file(path));
    return trainer.restore(file.tensors, file.state).with_prefix(path.string());
}

Result<StyleChoice> choose_initial_style(model::Denoiser& base,
                                         const std::vector<std::string>& style_names,
                                         const AdapterData& data,
                                         const StyleChoiceOptions& options) {
    const int64_t styles = base->config().styles;
    if (styles < 1 || static_cast<int64_t>(style_names.size()) != styles) {
        return Status::invalid_argument("the base has " + std::to_string(styles) + " styles but " +
                                        std::to_string(style_names.size()) + " names");
    }
    if (options.times.empty()) return Status::invalid_argument("style choice needs times");
    // Each unit's first clips (originals: mirror images are their partners' content).
    std::map<int64_t, std::vector<int64_t>> units;
    for (int64_t i = 0; i < data.features.size(0); ++i) {
        const int64_t partner = data.partners[static_cast<size_t>(i)];
        if (partner >= 0 && partner < i) continue;
        auto& clips = units[data.clip_files[static_cast<size_t>(i)]];
        if (static_cast<int64_t>(clips.size()) < options.clips_per_unit) clips.push_back(i);
    }
    std::vector<int64_t> rows, row_unit, row_time;
    int64_t u = 0;
    for (const auto& [unit, clips] : units) {
        for (int64_t clip : clips) {
            for (int64_t t : options.times) {
                rows.push_back(clip);
                row_unit.push_back(u);
                row_time.push_back(t);
            }
        }
        ++u;
    }
    const int64_t unit_count = u;
    const auto n = static_cast<int64_t>(rows.size());
    at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(options.seed ^ 0x57E1EC7ull);
    at::Tensor index = torch::tensor(rows, torch::kLong);
    at::Tensor x0 = data.features.index_select(0, index);
    at::Tensor cond = data.condition.index_select(0, index);
    at::Tensor t = torch::tensor(row_time, torch::kLong);
    at::Tensor noise = at::randn(x0.sizes(), generator, x0.options());
    diffusion::CosineSchedule schedule;
    at::Tensor x_t = diffusion::q_sample(schedule, x0, t, noise);
    at::Tensor keep = torch::ones({n}, torch::kBool);
    // [S, U]: each unit's mean loss under each style.
    at::Tensor unit_loss = torch::zeros({styles, unit_count}, torch::kDouble);
    at::Tensor unit_rows = torch::zeros({unit_count}, torch::kDouble);
    at::Tensor owner = torch::tensor(row_unit, torch::kLong);
    unit_rows.index_add_(0, owner, torch::ones({n}, torch::kDouble));
    c10::InferenceMode inference;
    constexpr int64_t kChunk = 128;
    for (int64_t s = 0; s < styles; ++s) {
        const model::StyleCondition style = base->table_style(1 + s);
        for (int64_t begin = 0; begin < n; begin += kChunk) {
            const int64_t size = std::min(kChunk, n - begin);
            at::Tensor predicted = base->forward_styled(
                x_t.narrow(0, begin, size), t.narrow(0, begin, size), cond.narrow(0, begin, size),
                keep.narrow(0, begin, size), style);
            at::Tensor truth = x0.narrow(0, begin, size);
            at::Tensor loss =
                (predicted - truth).pow(2).mean(std::vector<int64_t>{1, 2}) +
                (velocity(predicted) - velocity(truth)).pow(2).mean(std::vector<int64_t>{1, 2});
            unit_loss[s].index_add_(0, owner.narrow(0, begin, size), loss.to(torch::kDouble));
        }
    }
    unit_loss = unit_loss / unit_rows.unsqueeze(0);
    at::Tensor best = unit_loss.argmin(/*dim=*/0);  // [U]
    at::Tensor votes = torch::zeros({styles}, torch::kDouble);
    votes.index_add_(0, best, torch::ones({unit_count}, torch::kDouble));
    if (options.noise_multiplier > 0) {
        at::Generator noise_rng =
            at::make_generator<at::CPUGeneratorImpl>(step_seed(options.noise_seed, 3, 0));
        votes = votes + at::randn({styles}, noise_rng, torch::TensorOptions(torch::kDouble)) *
                            options.noise_multiplier;
    }
    StyleChoice choice;
    choice.row = 1 + votes.argmax().item<int64_t>();
    choice.name = style_names[static_cast<size_t>(choice.row - 1)];
    at::Tensor mean_loss = unit_loss.mean(/*dim=*/1);
    for (int64_t s = 0; s < styles; ++s) {
        choice.votes.push_back(votes[s].item<double>());
        choice.losses.push_back(mean_loss[s].item<double>());
    }
    return choice;
}

}  // namespace sb::site
