#include "common/diffusion/ddim.h"

#include <torch/torch.h>

#include <cmath>
#include <string>

namespace sb::diffusion {

Result<DdimGrid> make_ddim_grid(std::span<const double> schedule_alpha_bar, int steps) {
    const int64_t total = static_cast<int64_t>(schedule_alpha_bar.size());
    if (steps < 1 || steps > total) {
        return Status::invalid_argument("DDIM steps " + std::to_string(steps) + " outside [1, " +
                                        std::to_string(total) + "] (the model's diffusion times)");
    }
    for (int64_t t = 0; t < total; ++t) {
        const double ab = schedule_alpha_bar[static_cast<size_t>(t)];
        const bool decreasing = t == 0 || ab < schedule_alpha_bar[static_cast<size_t>(t - 1)];
        if (!(ab > 0.0 && ab <= 1.0) || !decreasing) {
            return Status::invalid_argument("noise schedule: alpha_bar[" + std::to_string(t) +
                                            "] = " + std::to_string(ab) +
                                            " is not strictly decreasing in (0, 1]");
        }
    }
    DdimGrid grid;
    grid.alpha_bar.push_back(1.0);
    for (int64_t i = 1; i <= steps; ++i) {
        const int64_t tau = i * total / steps - 1;
        grid.timesteps.push_back(tau);
        grid.alpha_bar.push_back(schedule_alpha_bar[static_cast<size_t>(tau)]);
    }
    return grid;
}

namespace {

void check_level(const DdimGrid& grid, int i) {
    TORCH_CHECK(i >= 1 && i <= grid.steps(), "DDIM step ", i, " outside [1, ", grid.steps(), "]");
}

}  // namespace

at::Tensor ddim_decode_step(const at::Tensor& x_i, const at::Tensor& x0_hat, const DdimGrid& grid,
                            int i) {
    check_level(grid, i);
    if (i == 1) return x0_hat;
    const double ab = grid.alpha_bar[static_cast<size_t>(i)];
    const double ab_prev = grid.alpha_bar[static_cast<size_t>(i - 1)];
    // x_{i-1} = sqrt(ab_prev) x0 + sqrt(1 - ab_prev) eps, eps = (x_i - sqrt(ab) x0) / sqrt(1 - ab)
    //         = c x_i + (sqrt(ab_prev) - c sqrt(ab)) x0 with c = sqrt((1 - ab_prev) / (1 - ab)).
    const double c = std::sqrt((1.0 - ab_prev) / (1.0 - ab));
    const double c0 = std::sqrt(ab_prev) - c * std::sqrt(ab);
    return x_i * c + x0_hat * c0;
}

at::Tensor ddim_invert_step(const at::Tensor& x_prev, const at::Tensor& x0_hat,
                            const DdimGrid& grid, int i) {
    check_level(grid, i);
    const double ab = grid.alpha_bar[static_cast<size_t>(i)];
    const double ab_prev = grid.alpha_bar[static_cast<size_t>(i - 1)];
    // eps = (x_prev - sqrt(ab) f) / sqrt(1 - ab): the model's noise estimate at level i.
    // x0 on the line through x_prev: (x_prev - sqrt(1 - ab_prev) eps) / sqrt(ab_prev).
    // x_i = sqrt(ab) x0 + sqrt(1 - ab) eps, expanded into coefficients of x_prev and f.
    const double s = std::sqrt(1.0 - ab);
    const double s_prev = std::sqrt(1.0 - ab_prev);
    const double r = std::sqrt(ab / ab_prev);
    // x_i = r (x_prev - s_prev eps) + s eps = r x_prev + (s - r s_prev) eps
    const double k = (s - r * s_prev) / s;
    const double c_prev = r + k;
    const double c_f = -k * std::sqrt(ab);
    return x_prev * c_prev + x0_hat * c_f;
}

at::Tensor ddim_invert(X0Denoiser& denoiser, const at::Tensor& x0, const DdimGrid& grid,
                       const StepObserver& observer) {
    return ddim_invert_from(denoiser, x0, 0, grid, observer);
}

at::Tensor ddim_invert_from(X0Denoiser& denoiser, const at::Tensor& x_start, int start_level,
                            const DdimGrid& grid, const StepObserver& observer) {
    TORCH_CHECK(x_start.dim() == 3, "ddim_invert: expected x [B,T,F], got ", x_start.sizes());
    TORCH_CHECK(start_level >= 0 && start_level <= grid.steps(), "ddim_invert: start level ",
                start_level, " outside [0, ", grid.steps(), "]");
    torch::NoGradGuard no_grad;
    at::Tensor x = x_start;
    for (int i = start_level + 1; i <= grid.steps(); ++i) {
        const at::Tensor x0_hat =
            denoiser.predict_x0(x, grid.timesteps[static_cast<size_t>(i - 1)]);
        x = ddim_invert_step(x, x0_hat, grid, i);
        if (observer) observer(i, x);
    }
    return x;
}

DdimGrid truncated_grid(const DdimGrid& grid, int levels) {
    TORCH_CHECK(levels >= 1 && levels <= grid.steps(), "truncated grid: ", levels,
                " levels outside [1, ", grid.steps(), "]");
    DdimGrid out;
    out.timesteps.assign(grid.timesteps.begin(), grid.timesteps.begin() + levels);
    out.alpha_bar.assign(grid.alpha_bar.begin(), grid.alpha_bar.begin() + levels + 1);
    return out;
}

int grid_level_at_or_below(const DdimGrid& grid, int64_t time) {
    int level = 0;
    for (int i = 1; i <= grid.steps(); ++i) {
        if (grid.timesteps[static_cast<size_t>(i - 1)] <= time) level = i;
    }
    return level;
}

at::Tensor ddim_decode(X0Denoiser& denoiser, const at::Tensor& latent, const DdimGrid& grid,
                       const StepObserver& observer) {
    TORCH_CHECK(latent.dim() == 3, "ddim_decode: expected latent [B,T,F], got ", latent.sizes());
    torch::NoGradGuard no_grad;
    at::Tensor x = latent;
    for (int i = grid.steps(); i >= 1; --i) {
        const at::Tensor x0_hat =
            denoiser.predict_x0(x, grid.timesteps[static_cast<size_t>(i - 1)]);
        x = ddim_decode_step(x, x0_hat, grid, i);
        if (observer) observer(i - 1, x);
    }
    return x;
}

}  // namespace sb::diffusion
