#pragma once

#include <cstdint>
#include <vector>

// The cosine noise schedule's cumulative signal levels, torch-free, for the model (a denoiser
// that predicts v needs them to give x0) and for the diffusion layer's schedule.
namespace sb::model {

// Ref: Nichol & Dhariwal, "Improved Denoising Diffusion Probabilistic Models" (2021), eq. 17;
// as in EDGE (cosine_beta_schedule). alpha_bar(t) = prod_{i <= t} (1 - beta_i) with
// beta_i = min(1 - f(i + 1) / f(i), max_beta), f(u) = cos^2(((u / T) + s) / (1 + s) * pi / 2),
// in double. Entry t is the level of integer time t in [0, T). Throws std::invalid_argument on
// timesteps < 1, offset <= 0 or max_beta outside (0, 1).
struct NoiseLevels {
    std::vector<double> betas;       // [T]
    std::vector<double> alpha_bars;  // [T]
};
NoiseLevels cosine_noise_levels(int64_t timesteps = 1000, double offset = 0.008,
                                double max_beta = 0.999);

}  // namespace sb::model
