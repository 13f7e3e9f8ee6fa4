#include "common/model/noise_levels.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace sb::model {

NoiseLevels cosine_noise_levels(int64_t timesteps, double offset, double max_beta) {
    if (timesteps < 1 || offset <= 0 || max_beta <= 0 || max_beta >= 1) {
        throw std::invalid_argument(
            "cosine schedule: need timesteps >= 1, offset > 0 and 0 < max_beta < 1");
    }
    const double T = static_cast<double>(timesteps);
    auto f = [&](double u) {
        const double c = std::cos((u / T + offset) / (1.0 + offset) * std::numbers::pi / 2.0);
        return c * c;
    };
    NoiseLevels levels;
    double alpha_bar = 1.0;
    for (int64_t t = 0; t < timesteps; ++t) {
        const double u = static_cast<double>(t);
        const double beta = std::min(1.0 - f(u + 1.0) / f(u), max_beta);
        alpha_bar *= 1.0 - beta;
        levels.betas.push_back(beta);
        levels.alpha_bars.push_back(alpha_bar);
    }
    return levels;
}

}  // namespace sb::model
