#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "common/util/status.h"

// Deterministic DDIM (eta = 0) for x0-predicting denoisers: inversion x0 -> x_T and decoding
// x_T -> x0 on ONE grid of noise levels shared by both directions.
//
// Ref: Song, Meng, Ermon, "Denoising Diffusion Implicit Models" (ICLR 2021), eq. 12 with
// sigma = 0; inversion as in Su et al., "Dual Diffusion Implicit Bridges" (ICLR 2023), with the
// step convention below (the model is always evaluated at the grid level of the step's noisier
// end, in both directions, so that one grid serves both and nothing is off by one).
//
// Grid: levels 0..S with alpha_bar[0] = 1 (clean data) and alpha_bar[i] = schedule(tau_i) for the
// S diffusion times tau_1 < ... < tau_S = T-1. Step i joins level i-1 and level i; it is the
// straight line through the pair (x0_hat, eps_hat):
//     x_i     = sqrt(ab_i)     x0_hat + sqrt(1 - ab_i)     eps_hat
//     x_{i-1} = sqrt(ab_{i-1}) x0_hat + sqrt(1 - ab_{i-1}) eps_hat
// Decoding (i = S..1) takes x0_hat = f(x_i, tau_i) and eps_hat from x_i. Inversion (i = 1..S)
// does not know x_i yet and evaluates the model on x_{i-1} at tau_i: eps_hat = (x_{i-1} -
// sqrt(ab_i) f(x_{i-1}, tau_i)) / sqrt(1 - ab_i), x0_hat from x_{i-1}. So whenever the model's
// noise estimate does not depend on its input, decoding retraces inversion exactly.
// No x0 clipping anywhere.
namespace sb::diffusion {

// What DDIM needs from a model: the clean-sample prediction at an integer diffusion time.
// Implementations bind everything that does not change between steps (the condition, caches).
class X0Denoiser {
public:
    virtual ~X0Denoiser() = default;
    // x_t: [B, T, F] float (or double), the noisy sample at diffusion time t (0 <= t < T_train);
    // returns x0_hat [B, T, F], same dtype. Must be differentiable in x_t for KMCG.
    virtual at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) = 0;
};

// A denoiser from a function, for tests and small adapters.
class FunctionDenoiser : public X0Denoiser {
public:
    using Function = std::function<at::Tensor(const at::Tensor& x_t, int64_t t)>;
    explicit FunctionDenoiser(Function f) : f_(std::move(f)) {}
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override { return f_(x_t, t); }

private:
    Function f_;
};

struct DdimGrid {
    std::vector<int64_t> timesteps;  // [S] tau_1 < ... < tau_S (T_train - 1 unless truncated)
    std::vector<double> alpha_bar;   // [S + 1]: 1 at level 0, then schedule(tau_i)
    int steps() const { return static_cast<int>(timesteps.size()); }
};

// The grid of `steps` levels over a schedule of T_train = schedule_alpha_bar.size() times:
// tau_i = floor(i * T_train / S) - 1, so S = T_train visits every time and tau_S = T_train - 1.
// Errors: steps outside [1, T_train], or a schedule that is not strictly decreasing in (0, 1].
Result<DdimGrid> make_ddim_grid(std::span<const double> schedule_alpha_bar, int steps);

// The first `levels` levels of `grid` (1 <= levels <= grid.steps()): the same times, the top
// at tau_levels. Inverting and decoding on it stop and start at that noise level.
DdimGrid truncated_grid(const DdimGrid& grid, int levels);

// One decoding step from level i to level i-1 given the model's prediction at level i:
//   x_i, x0_hat: [B, T, F]; returns x_{i-1}. For i = 1 the result is x0_hat itself.
at::Tensor ddim_decode_step(const at::Tensor& x_i, const at::Tensor& x0_hat, const DdimGrid& grid,
                            int i);
// One inversion step from level i-1 to level i given f(x_{i-1}, tau_i): returns x_i.
at::Tensor ddim_invert_step(const at::Tensor& x_prev, const at::Tensor& x0_hat,
                            const DdimGrid& grid, int i);

// Called after each step with the level reached and the sample there (for tests, progress).
using StepObserver = std::function<void(int level, const at::Tensor& x)>;

// x0: [B, T, F] clean sample -> latent at level S (diffusion time T_train - 1). No gradients.
at::Tensor ddim_invert(X0Denoiser& denoiser, const at::Tensor& x0, const DdimGrid& grid,
                       const StepObserver& observer = {});
// The same from a sample already at level `start_level` (0: x_start is the clean sample, as
// ddim_invert): steps start_level + 1 .. S. x_start: [B, T, F].
at::Tensor ddim_invert_from(X0Denoiser& denoiser, const at::Tensor& x_start, int start_level,
                            const DdimGrid& grid, const StepObserver& observer = {});
// The highest grid level whose diffusion time is at most `time` (0 when even level 1 is above
// it): where a sample noised to `time` joins the grid.
int grid_level_at_or_below(const DdimGrid& grid, int64_t time);
// latent: [B, T, F] at level S -> x0 [B, T, F]. No gradients.
at::Tensor ddim_decode(X0Denoiser& denoiser, const at::Tensor& latent, const DdimGrid& grid,
                       const StepObserver& observer = {});

}  // namespace sb::diffusion
