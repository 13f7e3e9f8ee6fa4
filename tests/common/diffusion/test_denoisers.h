#pragma once

#include <ATen/core/Tensor.h>

#include <cmath>
#include <vector>

#include "common/diffusion/ddim.h"

// Small denoisers with known behaviour for the sampler tests.
namespace sb::test {

// alpha_bar of the models' cosine schedule (diffusion/schedule.h) with `total` times.
std::vector<double> cosine_alpha_bar(int total = 1000);

// Data x0 ~ N(mu, sigma^2) per entry: the exact posterior mean E[x0 | x_t] is linear in x_t, so
// DDIM follows the probability-flow ODE up to discretisation error only.
class GaussianDenoiser : public diffusion::X0Denoiser {
public:
    GaussianDenoiser(std::vector<double> alpha_bar, double mu, double sigma)
        : alpha_bar_(std::move(alpha_bar)), mu_(mu), sigma_(sigma) {}
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;

private:
    std::vector<double> alpha_bar_;
    double mu_;
    double sigma_;
};

// A denoiser whose noise estimate is a fixed tensor, whatever its input:
// f(x, t) = (x - sqrt(1 - ab_t) eps) / sqrt(ab_t). DDIM decoding retraces its inversion exactly.
class FixedNoiseDenoiser : public diffusion::X0Denoiser {
public:
    FixedNoiseDenoiser(std::vector<double> alpha_bar, at::Tensor eps)
        : alpha_bar_(std::move(alpha_bar)), eps_(std::move(eps)) {}
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;

private:
    std::vector<double> alpha_bar_;
    at::Tensor eps_;
};

}  // namespace sb::test
