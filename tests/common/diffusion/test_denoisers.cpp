#include "tests/common/diffusion/test_denoisers.h"

#include <torch/torch.h>

#include <algorithm>

namespace sb::test {

std::vector<double> cosine_alpha_bar(int total) {
    const double s = 0.008;
    const double pi = 3.14159265358979323846;
    auto f = [&](double t) {
        const double c = std::cos((t / total + s) / (1.0 + s) * pi / 2.0);
        return c * c;
    };
    std::vector<double> alpha_bar;
    double product = 1.0;
    for (int t = 0; t < total; ++t) {
        const double beta = std::min(1.0 - f(t + 1) / f(t), 0.999);
        product *= 1.0 - beta;
        alpha_bar.push_back(product);
    }
    return alpha_bar;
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
