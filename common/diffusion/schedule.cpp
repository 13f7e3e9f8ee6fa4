#include "common/diffusion/schedule.h"

#include <torch/torch.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "common/model/noise_levels.h"

namespace sb::diffusion {

CosineSchedule::CosineSchedule(const CosineScheduleOptions& options) {
    if (options.timesteps < 1 || options.offset <= 0 || options.max_beta <= 0 ||
        options.max_beta >= 1) {
        throw std::invalid_argument(
            "CosineSchedule: need timesteps >= 1, offset > 0 and "
            "0 < max_beta < 1");
    }
    // The model layer's levels (a v-predicting denoiser needs them too).
    model::NoiseLevels levels =
        model::cosine_noise_levels(options.timesteps, options.offset, options.max_beta);
    betas_ = std::move(levels.betas);
    alpha_bars_ = std::move(levels.alpha_bars);
}

namespace {

// Per-batch coefficients [B, 1, ..., 1] in x's dtype: a(alpha_bar_t) for each t.
template <typename F>
at::Tensor coefficient(const CosineSchedule& schedule, const at::Tensor& t, const at::Tensor& like,
                       F a) {
    TORCH_CHECK(t.dim() == 1 && t.scalar_type() == at::kLong,
                "expected timesteps t of shape [B] int64, got ", t.sizes(), " ", t.scalar_type());
    TORCH_CHECK(like.dim() >= 1 && like.size(0) == t.size(0),
                "expected x of shape [B, ...] with B = ", t.size(0), ", got ", like.sizes());
    at::Tensor steps = t.to(at::kCPU).contiguous();
    const int64_t* data = steps.data_ptr<int64_t>();
    std::vector<double> values(static_cast<size_t>(t.size(0)));
    for (size_t i = 0; i < values.size(); ++i) {
        TORCH_CHECK(data[i] >= 0 && data[i] < schedule.timesteps(), "timestep ", data[i],
                    " is outside [0, ", schedule.timesteps(), ")");
        values[i] = a(schedule.alpha_bar(data[i]));
    }
    std::vector<int64_t> shape(static_cast<size_t>(like.dim()), 1);
    shape[0] = t.size(0);
    return torch::tensor(values, torch::kDouble).view(shape).to(like.options());
}

}  // namespace

at::Tensor q_sample(const CosineSchedule& schedule, const at::Tensor& x0, const at::Tensor& t,
                    const at::Tensor& eps) {
    TORCH_CHECK(x0.sizes() == eps.sizes(), "q_sample: x0 ", x0.sizes(), " and eps ", eps.sizes(),
                " differ in shape");
    auto signal = coefficient(schedule, t, x0, [](double ab) { return std::sqrt(ab); });
    auto noise = coefficient(schedule, t, x0, [](double ab) { return std::sqrt(1.0 - ab); });
    return signal * x0 + noise * eps;
}

at::Tensor eps_from_x0(const CosineSchedule& schedule, const at::Tensor& x_t, const at::Tensor& t,
                       const at::Tensor& x0) {
    TORCH_CHECK(x_t.sizes() == x0.sizes(), "eps_from_x0: x_t ", x_t.sizes(), " and x0 ", x0.sizes(),
                " differ in shape");
    auto signal = coefficient(schedule, t, x_t, [](double ab) { return std::sqrt(ab); });
    auto inv_noise =
        coefficient(schedule, t, x_t, [](double ab) { return 1.0 / std::sqrt(1.0 - ab); });
    return (x_t - signal * x0) * inv_noise;
}

at::Tensor x0_from_eps(const CosineSchedule& schedule, const at::Tensor& x_t, const at::Tensor& t,
                       const at::Tensor& eps) {
    TORCH_CHECK(x_t.sizes() == eps.sizes(), "x0_from_eps: x_t ", x_t.sizes(), " and eps ",
                eps.sizes(), " differ in shape");
    auto noise = coefficient(schedule, t, x_t, [](double ab) { return std::sqrt(1.0 - ab); });
    auto inv_signal = coefficient(schedule, t, x_t, [](double ab) { return 1.0 / std::sqrt(ab); });
    return (x_t - noise * eps) * inv_signal;
}

}  // namespace sb::diffusion
