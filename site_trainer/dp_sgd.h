#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "common/model/capture.h"

// Per-unit gradients for DP-SGD, from the activations a forward pass recorded
// (common/model/capture.h): each unit's gradient norm, then the sum of the units' gradients
// each scaled by its own weight (the clipping factor), written into the parameters' .grad.
//
// Cost: one backward pass that computes activation gradients only (no parameter gradients),
// then per layer either the "ghost" norm or the materialized per-unit gradient, whichever takes
// fewer multiply-adds for the layer's shape, and one GEMM per layer for the weighted sum. No
// second backward pass.
//   Linear weight, rows t of one unit with input a_t and output gradient g_t:
//     G = sum_t g_t a_t^T,  ||G||^2 = sum_{t,t'} (a_t . a_t')(g_t . g_t')     (ghost, N^2 (in+out))
//                       or  ||G||^2 computed from G itself                   (direct, N in out)
//   Linear bias: sum_t g_t.  LayerNorm: weight sum_t g_t * xhat_t, bias sum_t g_t.
//   A raw tensor selected for rows (the null condition): the sum of those rows' gradients.
// Ref: Goodfellow, "Efficient Per-Example Gradient Computations" (2015); Li, Tramer, Liang,
// Hashimoto, "Large Language Models Can Be Strong Differentially Private Learners" (ICLR 2022,
// ghost clipping).
//
// Rows and units: the forward pass ran on `units * rows_per_unit` rows, unit u owning rows
// [u R, (u + 1) R) (a clip and its K noise draws). Valid because no layer of the denoiser mixes
// rows (no batch statistics), so a row's output depends on its own inputs only.
namespace sb::site {

class PerUnitGradients {
public:
    // unit_loss_sum: scalar, the sum over units of each unit's loss. Runs the backward pass
    // (the graph is released) and computes the norms. `capture` must hold every use of every
    // parameter of the pass.
    PerUnitGradients(const model::ActivationCapture& capture, const at::Tensor& unit_loss_sum,
                     int64_t units);

    // [units] float64: the L2 norm of each unit's gradient over all captured parameters.
    const at::Tensor& norms() const { return norms_; }

    // weights: [units]. Sets .grad of every captured parameter to sum_u weights[u] * g_u.
    void write_weighted_sum(const at::Tensor& weights) const;

    // Every parameter the capture covers, once each.
    std::vector<at::Tensor> parameters() const;

private:
    struct LinearGroup {
        torch::nn::LinearImpl* layer;
        at::Tensor input;     // [U, N, in]: all the layer's uses, unit-major
        at::Tensor gradient;  // [U, N, out]
    };
    struct NormGroup {
        torch::nn::LayerNormImpl* layer;
        at::Tensor normalized;  // [U, N, d]: xhat
        at::Tensor gradient;    // [U, N, d]
    };
    struct SelectGroup {
        at::Tensor parameter;  // [1, ...]
        at::Tensor per_unit;   // [U, ...]: each unit's gradient of the parameter
    };

    int64_t units_;
    std::vector<LinearGroup> linears_;
    std::vector<NormGroup> norm_groups_;
    std::vector<SelectGroup> selects_;
    at::Tensor norms_;
};

// Per-unit clipping factors min(1, C / ||g_u||): [units] float32 from norms [units].
at::Tensor clip_factors(const at::Tensor& norms, double clip_norm);

}  // namespace sb::site
