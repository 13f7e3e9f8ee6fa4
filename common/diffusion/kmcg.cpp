#include "common/diffusion/kmcg.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>
#include <numbers>
#include <vector>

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

// The blended projection: the displacement `projected - x` at the measured entries, spread along
// T over `blend` frames on each side by a raised-cosine kernel (1 at distance 0) and normalised
// where the kernels of several keyframes overlap (a weighted mean of their displacements, never
// their sum, which overshot both keyframes by up to 2x), moves the neighbours; then the measured
// entries are set to `projected` exactly. The neighbours move by the whole displacement, noise
// included: spreading only its signal part (the model's own noise estimate in place of the
// projection's fresh noise) left the noise of a keyframe inconsistent with its neighbours' and
// the tiny models answered with 17 cm root jumps at the keyframes (measured 2026-12-13).
// The kernel and the coverage depend only on the mask, so they are built once per decoding.
class BlendedProjection {
public:
    // like: [B, T, F] (shape and dtype of the iterates); measured [B or 1, T, F] bool.
    BlendedProjection(const at::Tensor& like, const at::Tensor& measured, int blend)
        : measured_(measured), blend_(blend) {
        if (blend <= 0) return;
        // band_[t][s] = 0.5 (1 + cos(pi (t - s) / (B + 1))) for |t - s| <= B, else 0.
        const int64_t frames = like.size(1);
        const at::Tensor position = torch::arange(frames, like.options());
        const at::Tensor distance = position.unsqueeze(1) - position.unsqueeze(0);  // [T, T]
        band_ = torch::where(distance.abs() <= blend,
                             (1.0 + torch::cos(distance * (std::numbers::pi / (blend + 1)))) * 0.5,
                             torch::zeros_like(distance));
        coverage_ =
            spread(measured.to(like.scalar_type()).expand_as(like).contiguous()).clamp_min(1.0);
    }

    // x, projected [B, T, F].
    at::Tensor operator()(const at::Tensor& x, const at::Tensor& projected) const {
        if (blend_ <= 0) return torch::where(measured_, projected, x);
        const at::Tensor displacement =
            torch::where(measured_, projected - x, torch::zeros_like(x));
        return torch::where(measured_, projected, x + spread(displacement) / coverage_);
    }

private:
    // [B, T, F]: each feature's series along T convolved with the kernel (zero padded), as one
    // [T, T] x [T, F] GEMM per batch row with the banded matrix. The 1-D convolution this
    // replaces ([B * F, 1, T] through oneDNN) cost more per KMCG step than the rest of the
    // transfer's own work (perf, 2026-12-24).
    at::Tensor spread(const at::Tensor& v) const {
        if (v.size(0) == 1) return at::mm(band_, v.select(0, 0)).unsqueeze(0);
        std::vector<at::Tensor> rows;
        for (int64_t b = 0; b < v.size(0); ++b) rows.push_back(at::mm(band_, v.select(0, b)));
        return at::stack(rows, /*dim=*/0);
    }

    at::Tensor measured_;
    int blend_;
    at::Tensor band_;      // [T, T] the raised-cosine kernel of each frame's neighbours
    at::Tensor coverage_;  // [B, T, F] summed kernel weights, at least 1
};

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
    TORCH_CHECK(options.content >= 0.0 && options.content <= 1.0,
                "KMCG: content weight must be in [0, 1], got ", options.content);
    torch::NoGradGuard no_grad;
    at::Generator generator = at::detail::createCPUGenerator(options.seed);
    const at::Tensor measured = measurement.mask > 0;
    const BlendedProjection project(latent, measured, options.blend_frames);
    // [B or 1, 1, F]: c on every channel some keyframe measures.
    const at::Tensor content = options.content > 0.0
                                   ? measurement.mask.amax(1, /*keepdim=*/true) * options.content
                                   : at::Tensor();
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
        if (content.defined()) x0_hat = x0_hat + (measurement.values - x0_hat) * content;
        at::Tensor next = ddim_decode_step(x, x0_hat, grid, i);
        if (correction.defined()) next = next - correction;
        if (options.project) {
            at::Tensor projected;
            if (i == 1) {
                projected = measurement.values;
            } else {
                const double ab_prev = grid.alpha_bar[static_cast<size_t>(i - 1)];
                at::Tensor noise;
                if (options.noise == MeasurementNoise::kFresh) {
                    noise = at::randn(x.sizes(), generator, x.options());
                } else {
                    const double ab = grid.alpha_bar[static_cast<size_t>(i)];
                    noise = (x - x0_hat * std::sqrt(ab)) / std::sqrt(1.0 - ab);
                }
                projected =
                    measurement.values * std::sqrt(ab_prev) + noise * std::sqrt(1.0 - ab_prev);
            }
            next = project(next, projected);
        }
        x = next;
        if (observer) observer(i - 1, x);
    }
    return x;
}

}  // namespace sb::diffusion
