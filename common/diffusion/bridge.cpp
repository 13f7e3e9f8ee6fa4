#include "common/diffusion/bridge.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

namespace sb::diffusion {

at::Tensor guided_rows(int64_t windows) {
    const at::Tensor window = torch::arange(windows, torch::kLong);
    return torch::cat({window, window});
}

namespace {

at::Tensor vector_tensor(const std::vector<float>& values) {
    return torch::tensor(values, torch::kFloat);
}

}  // namespace

CachedModelDenoiser::CachedModelDenoiser(model::Denoiser denoiser, const at::Tensor& condition,
                                         const DdimGrid& grid, double guidance)
    : denoiser_(std::move(denoiser)), guidance_(guidance), timesteps_(grid.timesteps) {
    TORCH_CHECK(condition.dim() == 3, "expected condition [N, W, C], got ", condition.sizes());
    TORCH_CHECK(std::isfinite(guidance) && guidance >= 0, "guidance must be finite and >= 0, got ",
                guidance);
    torch::NoGradGuard no_grad;
    if (guidance_ == 1.0) {
        cache_ = denoiser_->prepare(condition, timesteps_);
        return;
    }
    // Guided: one cache over [conditioned rows; null rows], so each step is one forward of 2N
    // rows rather than two of N (at batch 1 the dispatch overhead would double otherwise).
    const int64_t n = condition.size(0);
    const at::Tensor keep =
        torch::cat({torch::ones({n}, torch::kBool), torch::zeros({n}, torch::kBool)});
    cache_ = denoiser_->prepare(torch::cat({condition, condition}), timesteps_, keep);
    guided_rows_ = guided_rows(n);
}

at::Tensor CachedModelDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    // The grid is ascending: find t's step.
    const auto it = std::lower_bound(timesteps_.begin(), timesteps_.end(), t);
    TORCH_CHECK(it != timesteps_.end() && *it == t, "diffusion time ", t,
                " is not on the grid this denoiser was prepared for");
    const auto step = static_cast<size_t>(it - timesteps_.begin());
    if (guidance_ == 1.0) return denoiser_->forward_cached(x_t, step, cache_);
    const int64_t n = x_t.size(0);
    TORCH_CHECK(n == guided_rows_.size(0) / 2, "guided denoiser: expected x_t of ",
                guided_rows_.size(0) / 2, " windows, got ", x_t.sizes());
    const at::Tensor both = denoiser_->forward_cached(x_t, step, cache_, guided_rows_);
    const at::Tensor conditional = both.narrow(0, 0, n);
    const at::Tensor null = both.narrow(0, n, n);
    return null + guidance_ * (conditional - null);
}

Standardizer::Standardizer(const motion::Standardization& s)
    : feature_mean(vector_tensor(s.feature_mean)),
      feature_std(vector_tensor(s.feature_std)),
      condition_mean(vector_tensor(s.condition_mean)),
      condition_std(vector_tensor(s.condition_std)) {}

at::Tensor Standardizer::features_to_model(const at::Tensor& raw) const {
    return (raw - feature_mean) / feature_std;
}
at::Tensor Standardizer::features_to_raw(const at::Tensor& standardized) const {
    return standardized * feature_std + feature_mean;
}
at::Tensor Standardizer::condition_to_model(const at::Tensor& raw) const {
    return (raw - condition_mean) / condition_std;
}

namespace {

WindowPlan plan_for(const StyleModel& model, const at::Tensor& condition_raw, int64_t min_overlap) {
    TORCH_CHECK(condition_raw.dim() == 3, "expected condition [B, T, C], got ",
                condition_raw.sizes());
    const int64_t model_frames = model.denoiser->config().frames;
    if (min_overlap <= 0) min_overlap = std::max<int64_t>(1, model_frames / 3);
    return plan_windows(condition_raw.size(1), model_frames, min_overlap);
}

std::unique_ptr<X0Denoiser> make_window_denoiser_or_cached(const WindowDenoiserFactory& make,
                                                           const model::Denoiser& denoiser,
                                                           const at::Tensor& condition,
                                                           const DdimGrid& grid, double guidance) {
    if (make) return make(denoiser, condition, grid, guidance);
    return std::make_unique<CachedModelDenoiser>(denoiser, condition, grid, guidance);
}

}  // namespace

StyleSampler::StyleSampler(const StyleModel& model, const at::Tensor& condition_raw,
                           const DdimGrid& grid, int64_t min_overlap, double guidance,
                           const WindowDenoiserFactory& make_window_denoiser)
    : standardizer_(*model.standardization),
      grid_(grid),
      plan_(plan_for(model, condition_raw, min_overlap)),
      window_denoiser_(make_window_denoiser_or_cached(
          make_window_denoiser, model.denoiser,
          split_windows(standardizer_.condition_to_model(condition_raw), plan_), grid_, guidance)),
      windowed_(*window_denoiser_, plan_) {}

at::Tensor StyleSampler::invert(const at::Tensor& features_raw, const StepObserver& observer) {
    return ddim_invert(windowed_, standardizer_.features_to_model(features_raw), grid_, observer);
}

at::Tensor StyleSampler::invert_renoised(const at::Tensor& features_raw, int start_level,
                                         const at::Tensor& noise, const StepObserver& observer) {
    TORCH_CHECK(start_level >= 0 && start_level <= grid_.steps(), "renoise level ", start_level,
                " outside [0, ", grid_.steps(), "]");
    if (start_level == 0) return invert(features_raw, observer);
    TORCH_CHECK(noise.sizes() == features_raw.sizes(), "renoise: noise ", noise.sizes(),
                " does not match the motion ", features_raw.sizes());
    const double ab = grid_.alpha_bar[static_cast<size_t>(start_level)];
    const at::Tensor start =
        standardizer_.features_to_model(features_raw) * std::sqrt(ab) + noise * std::sqrt(1.0 - ab);
    return ddim_invert_from(windowed_, start, start_level, grid_, observer);
}

at::Tensor StyleSampler::decode(const at::Tensor& latent, const KeyframeMeasurement* measurement,
                                const KmcgOptions& options, const StepObserver& observer) {
    at::Tensor x0 = measurement == nullptr
                        ? ddim_decode(windowed_, latent, grid_, observer)
                        : kmcg_decode(windowed_, latent, grid_, *measurement, options, observer);
    return standardizer_.features_to_raw(x0);
}

KeyframeMeasurement keyframe_measurement(const Standardizer& target,
                                         const motion::FeatureLayout& layout,
                                         const at::Tensor& source_features_raw,
                                         const std::vector<std::vector<int>>& keyframes,
                                         const Standardizer* source, double restyle) {
    TORCH_CHECK(restyle >= 0.0 && restyle <= 1.0, "keyframe restyle ", restyle, " outside [0, 1]");
    TORCH_CHECK(source != nullptr || restyle == 0.0,
                "a keyframe restyle needs the source model's standardization");
    TORCH_CHECK(source_features_raw.dim() == 3 &&
                    source_features_raw.size(0) == static_cast<int64_t>(keyframes.size()),
                "expected features [", keyframes.size(), ", T, F], got ",
                source_features_raw.sizes());
    const int64_t batch = source_features_raw.size(0);
    const int64_t frames = source_features_raw.size(1);
    const int64_t features = source_features_raw.size(2);
    const std::vector<bool> contact = layout.contact_mask();
    TORCH_CHECK(static_cast<int64_t>(contact.size()) == features, "layout has ", contact.size(),
                " features, motion ", features);
    std::vector<float> channel(static_cast<size_t>(features));
    for (int64_t f = 0; f < features; ++f)
        channel[static_cast<size_t>(f)] = contact[static_cast<size_t>(f)] ? 0.0f : 1.0f;
    at::Tensor mask = torch::zeros({batch, frames, features});
    const at::Tensor motion_channels = torch::tensor(channel);
    for (int64_t b = 0; b < batch; ++b) {
        for (int frame : keyframes[static_cast<size_t>(b)]) {
            TORCH_CHECK(frame >= 0 && frame < frames, "keyframe ", frame, " outside [0, ", frames,
                        ")");
            mask[b][frame].copy_(motion_channels);
        }
    }
    at::Tensor values = target.features_to_model(source_features_raw);
    if (restyle > 0.0) {
        values =
            values * (1.0 - restyle) + source->features_to_model(source_features_raw) * restyle;
    }
    return {values, mask};
}

std::vector<double> joint_positions(const motion::Motion& motion) {
    const std::vector<motion::Vec3> world = motion::forward_kinematics(motion);
    std::vector<double> positions;
    positions.reserve(world.size() * 3);
    for (const motion::Vec3& p : world) {
        positions.push_back(p.x);
        positions.push_back(p.y);
        positions.push_back(p.z);
    }
    return positions;
}

}  // namespace sb::diffusion
