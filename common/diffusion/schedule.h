#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

// The forward diffusion process: a cosine noise schedule and the conversions between the clean
// motion x0, the noise epsilon and the noisy x_t that every sampler and the trainer share.
namespace sb::diffusion {

// Ref: Nichol & Dhariwal, "Improved Denoising Diffusion Probabilistic Models" (2021), eq. 17;
// as in EDGE (cosine_beta_schedule). alpha_bar(t) = f(t + 1) / f(0) with
// f(u) = cos^2(((u / T) + s) / (1 + s) * pi / 2), betas clipped at max_beta, all in double.
// Timesteps are integers t in [0, T): t = 0 is the least noisy level, t = T - 1 the noisiest.
struct CosineScheduleOptions {
    int64_t timesteps = 1000;  // T
    double offset = 0.008;     // s: keeps beta small near t = 0
    double max_beta = 0.999;   // clip of beta_t near t = T - 1
};

class CosineSchedule {
public:
    explicit CosineSchedule(const CosineScheduleOptions& options = {});

    int64_t timesteps() const { return static_cast<int64_t>(betas_.size()); }
    double beta(int64_t t) const { return betas_.at(static_cast<size_t>(t)); }
    // Product of (1 - beta) up to and including t; strictly decreasing in t.
    double alpha_bar(int64_t t) const { return alpha_bars_.at(static_cast<size_t>(t)); }
    const std::vector<double>& alpha_bars() const { return alpha_bars_; }

private:
    std::vector<double> betas_;
    std::vector<double> alpha_bars_;
};

// The following take x tensors of shape [B, ...] (float32) and t: [B] int64 in [0, T), and
// broadcast one coefficient per batch element. Coefficients are computed in double.

// x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) eps.
at::Tensor q_sample(const CosineSchedule& schedule, const at::Tensor& x0, const at::Tensor& t,
                    const at::Tensor& eps);
// eps = (x_t - sqrt(alpha_bar_t) x0) / sqrt(1 - alpha_bar_t).
at::Tensor eps_from_x0(const CosineSchedule& schedule, const at::Tensor& x_t, const at::Tensor& t,
                       const at::Tensor& x0);
// x0 = (x_t - sqrt(1 - alpha_bar_t) eps) / sqrt(alpha_bar_t).
at::Tensor x0_from_eps(const CosineSchedule& schedule, const at::Tensor& x_t, const at::Tensor& t,
                       const at::Tensor& eps);

}  // namespace sb::diffusion
