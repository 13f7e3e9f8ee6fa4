#include "tests/common/diffusion/test_denoisers.h"

#include <torch/torch.h>

#include "common/diffusion/schedule.h"

namespace sb::test {

std::vector<double> cosine_alpha_bar(int total) {
    diffusion::CosineScheduleOptions options;
    options.timesteps = total;
    return diffusion::CosineSchedule(options).alpha_bars();
}

at::Tensor GaussianDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    const double ab = alpha_bar_[static_cast<size_t>(t)];
    const double var = sigma_ * sigma_;
    const double gain = std::sqrt(ab) * var / (ab * var + 1.0 - ab);
    return (x_t - std::sqrt(ab) * mu_) * gain + mu_;
}

at::Tensor FixedNoiseDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    const double ab = alpha_bar_[static_cast<size_t>(t)];
    return (x_t - eps_ * std::sqrt(1.0 - ab)) / std::sqrt(ab);
}

}  // namespace sb::test
