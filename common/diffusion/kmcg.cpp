#include "common/diffusion/kmcg.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>
#include <numbers>

namespace sb::diffusion {
namespace {

void check_measurement(const at::Tensor& x, const KeyframeMeasurement& m) {
    TORCH_CHECK(x.dim() == 3, "KMCG: expected x [B,T,F], got ", x.sizes());
    TORCH_CHECK(m.values.sizes() == x.sizes(), "KMCG: measurement ", m.values.sizes(),
                " does not match x ", x.sizes());
    TORCH_CHECK(m.mask.dim() == 3 && m.mask.size(1) == x.size(1) && m.mask.size(2) == x.size(2) &&
                    (m.mask.size(0) == 1 || m.mask.size(0) == x.size(0)),
                "KMCG: mask ", m.mask.sizes(), " does not broadcast to x ", x.sizes());
}

// Norms below this are treated as a satisfied constraint (no gradient step), avoiding 0/0.
constexpr double kTinyResidual = 1e-12;

// The projection's displacement M (target - x), spread over `blend` frames on each side of
// every measured entry by a raised-cosine kernel along T (1 at distance 0), then the measured
// entries set exactly: x [B, T, F], target [B, T, F], measured [B or 1, T, F] bool.
at::Tensor blended_projection(const at::Tensor& x, const at::Tensor& target,
                              const at::Tensor& measured, int blend) {
    if (blend <= 0) return torch::where(measured, target, x);
    const int64_t batch = x.size(0), frames = x.size(1), features = x.size(2);
    const at::Tensor displacement = torch::where(measured, target - x, torch::zeros_like(x));
    at::Tensor kernel = torch::arange(-blend, blend + 1, x.options());
    kernel = (1.0 + torch::cos(kernel * (std::numbers::pi / (blend + 1)))) * 0.5;
    // [B, T, F] -> [B * F, 1, T] for a 1-D convolution along time.
    const at::Tensor series =
        displacement.permute({0, 2, 1}).reshape({batch * features, 1, frames});
    const at::Tensor spread = torch::conv1d(series, kernel.view({1, 1, -1}), /*bias=*/{},
                                            /*stride=*/1, /*padding=*/blend)
                                  .view({batch, features, frames})
                                  .permute({0, 2, 1});
    return torch::where(measured, target, x + spread);
}

}  // namespace

ConstraintGradient constraint_gradient(X0Denoiser& denoiser, const at::Tensor& x, int64_t t,
                                       const KeyframeMeasurement& measurement) {
    check_measurement(x, measurement);
    torch::AutoGradMode grad_mode(true);
    at::Tensor iterate = x.detach().requires_grad_(true);
    at::Tensor x0_hat = denoiser.predict_x0(iterate, t);
    at::Tensor residual = (measurement.values - x0_hat) * measurement.mask;
    at::Tensor squared = residual.pow(2).sum({1, 2});  // [B]
    // Samples are independent, so the gradient of the sum is each sample's own gradient.
    at::Tensor grad_squared = torch::autograd::grad({squared.sum()}, {iterate})[0];
    at::Tensor norm = squared.detach().sqrt();
    // grad ||r|| = grad ||r||^2 / (2 ||r||); a zero residual needs no step.
    at::Tensor scale = torch::where(norm > kTinyResidual, 0.5 / norm.clamp_min(kTinyResidual),
                                    torch::zeros_like(norm));
    return {x0_hat.detach(), grad_squared * scale.view({-1, 1, 1}), norm};
}

at::Tensor kmcg_decode(X0Denoiser& denoiser, const at::Tensor& latent, const DdimGrid& grid,
                       const KeyframeMeasurement& measurement, const KmcgOptions& options,
                       const StepObserver& observer) {
    check_measurement(latent, measurement);
    TORCH_CHECK(options.alpha >= 0.0, "KMCG: alpha must be >= 0, got ", options.alpha);
    TORCH_CHECK(options.blend_frames >= 0, "KMCG: blend frames must be >= 0, got ",
                options.blend_frames);
    torch::NoGradGuard no_grad;
    at::Generator generator = at::detail::createCPUGenerator(options.seed);
    const at::Tensor measured = measurement.mask > 0;
    at::Tensor x = latent;
    for (int i = grid.steps(); i >= 1; --i) {
        const int64_t t = grid.timesteps[static_cast<size_t>(i - 1)];
        at::Tensor x0_hat;
        at::Tensor correction;
        if (options.gradient) {
            ConstraintGradient g = constraint_gradient(denoiser, x, t, measurement);
            x0_hat = g.x0_hat;
            // (alpha / ||r||) grad ||r||^2 = 2 alpha grad ||r|| (see kmcg.h).
            correction = g.gradient * (2.0 * options.alpha);
        } else {
            x0_hat = denoiser.predict_x0(x, t);
        }
        at::Tensor next = ddim_decode_step(x, x0_hat, grid, i);
        if (correction.defined()) next = next - correction;
        if (options.project) {
            at::Tensor noised_measurement;
            if (i == 1) {
                noised_measurement = measurement.values;
            } else {
                const double ab_prev = grid.alpha_bar[static_cast<size_t>(i - 1)];
                at::Tensor noise;
                if (options.noise == MeasurementNoise::kFresh) {
                    noise = at::randn(x.sizes(), generator, x.options());
                } else {
                    const double ab = grid.alpha_bar[static_cast<size_t>(i)];
                    noise = (x - x0_hat * std::sqrt(ab)) / std::sqrt(1.0 - ab);
                }
                noised_measurement =
                    measurement.values * std::sqrt(ab_prev) + noise * std::sqrt(1.0 - ab_prev);
            }
            next = blended_projection(next, noised_measurement, measured, options.blend_frames);
        }
        x = next;
        if (observer) observer(i - 1, x);
    }
    return x;
}

}  // namespace sb::diffusion
