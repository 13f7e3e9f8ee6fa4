#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

#include "common/diffusion/ddim.h"

// Keyframe Manifold Constraint Gradients: DDIM decoding that keeps the keyframes of a measured
// motion. Ref: Yin et al., "Scalable Motion Style Transfer with Constrained Diffusion
// Generation" (AAAI 2024), after Chung et al., "Improving Diffusion Models for Inverse Problems
// using Manifold Constraints" (MCG, NeurIPS 2022).
//
// The measurement y = H x: entries of the motion at the keyframes (the mask M = H^T H, 1 on the
// motion channels of keyframe frames). At decoding step i (level i -> i-1):
//   x0_hat = f(x_i, tau_i);  r = M (y - x0_hat);  W = I
//   x'     = DDIM step (eta = 0) from x_i with x0_hat
//   x''    = x' - (alpha / ||r||) grad_{x_i} ||r||^2          (gradient through the network)
//   x_{i-1} = (1 - M) x'' + M y_{i-1},  y_{i-1} = sqrt(ab_{i-1}) y + sqrt(1 - ab_{i-1}) noise
// The step is normalised by the residual as in MCG / DPS (alpha / ||r||); since
// grad ||r||^2 = 2 ||r|| grad ||r||, it equals 2 alpha grad ||r||. At the last step ab_0 = 1, so
// the keyframe entries are exactly y. Only the iterate needs a gradient; the model's parameters
// need none.
namespace sb::diffusion {

// What the keyframe entries are noised with when projected to the new level.
enum class MeasurementNoise {
    kFresh,      // fresh N(0, I) noise at every step from the seeded generator (as MCG)
    kPredicted,  // the model's own noise estimate eps_hat at that step (deterministic ODE)
};

struct KmcgOptions {
    bool gradient = true;  // apply the manifold constraint gradient step
    bool project = true;   // replace keyframe entries by the noised measurement
    double alpha = 1.0;    // step (alpha / ||r||) grad ||r||^2 on the residual (>= 0)
    // Frames on each side of a keyframe over which the projection's displacement is faded out
    // (0: the hard projection above, only the keyframe entries move). With B > 0 the projection
    // is x + S M (y_{i-1} - x): the keyframe's displacement also moves its neighbours, weighted
    // by a raised cosine 0.5 (1 + cos(pi d / (B + 1))) of the distance d <= B, so a keyframe the
    // model did not follow becomes a smooth bump instead of a one-frame jump (motion warping,
    // Witkin & Popovic, SIGGRAPH 1995). Where the kernels of keyframes closer than 2B + 1
    // overlap, their weights are normalised to sum to at most 1 (a weighted mean of the
    // displacements, not their sum). Keyframe entries still equal y_{i-1} exactly.
    int blend_frames = 0;
    MeasurementNoise noise = MeasurementNoise::kFresh;
    uint64_t seed = 0;  // of the projection noise (kFresh)
    // Content weight c in [0, 1]: at every step, before the DDIM step, x0_hat moves that share
    // of the way to y at every frame (not only the keyframes), on the channels the keyframes
    // measure: x0_hat <- x0_hat + c C (y - x0_hat), C = 1 on a channel measured at any keyframe.
    // 0: the paper's KMCG (y is read at the keyframes only). Not in the paper: on real walks
    // the target model rewrites the pose between keyframes in the last tenth of the noise
    // range, so sparse keyframes keep nothing of the source's content there (measured:
    // docs/transfer-quality.md, "KMCG's content weight").
    double content = 0.0;
};

// The keyframe measurement in the denoiser's (standardized) feature space.
struct KeyframeMeasurement {
    at::Tensor values;  // [B, T, F] y (the masked entries pinned, every frame read by content)
    at::Tensor mask;    // [B or 1, T, F] 1 where measured, 0 elsewhere; same dtype as values
};

// The data-consistency gradient at one iterate, for tests and tools.
struct ConstraintGradient {
    at::Tensor x0_hat;         // [B, T, F] f(x, t), detached
    at::Tensor gradient;       // [B, T, F] grad_x ||M (y - f(x, t))|| per sample
    at::Tensor residual_norm;  // [B] ||M (y - f(x, t))||
};
ConstraintGradient constraint_gradient(X0Denoiser& denoiser, const at::Tensor& x, int64_t t,
                                       const KeyframeMeasurement& measurement);

// Decodes `latent` [B, T, F] (level S) to x0 [B, T, F] under the keyframe constraint. With
// gradient = false and project = false it is exactly ddim_decode.
at::Tensor kmcg_decode(X0Denoiser& denoiser, const at::Tensor& latent, const DdimGrid& grid,
                       const KeyframeMeasurement& measurement, const KmcgOptions& options,
                       const StepObserver& observer = {});

}  // namespace sb::diffusion
