#pragma once

#include <ATen/core/Tensor.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>

#include <vector>

// What per-example gradients need from a forward pass, recorded without functorch or hooks.
//
// The denoiser's parameters are the weights and biases of Linear and LayerNorm layers plus two
// raw tensors (the null condition) that replace computed rows where a condition is dropped. A
// per-example gradient of a Linear weight is sum_t g_t a_t^T (a: the layer's input rows, g: the
// loss gradient at its output rows), of a LayerNorm weight sum_t g_t * xhat_t, of a raw tensor
// the output gradient of the rows that took it. The denoiser routes every such use through
// apply_linear / apply_norm / select_parameter; inside a CaptureScope they record the use
// (otherwise they only compute). site_trainer/dp_sgd.h turns the record into per-unit gradient
// norms and clipped sums.
//
// The scope is per thread, like torch::NoGradGuard: the forward pass runs on the thread that
// opened it (LibTorch's intra-op threads never run module code).
namespace sb::model {

struct LinearUse {
    torch::nn::LinearImpl* layer = nullptr;
    at::Tensor input;   // [rows, ..., in]
    at::Tensor output;  // [rows, ..., out]
};

struct NormUse {
    torch::nn::LayerNormImpl* layer = nullptr;  // normalized over the last dim only
    at::Tensor input;                           // [rows, ..., d]
    at::Tensor output;                          // [rows, ..., d]
};

// output = where(keep, computed, parameter) along the rows: the rows with keep false took the
// parameter (broadcast over the rows).
struct SelectUse {
    at::Tensor parameter;  // [1, D1, ...]: the whole parameter (the use read a prefix)
    at::Tensor keep;       // [rows] bool
    at::Tensor output;     // [rows, ...]
};

struct ActivationCapture {
    std::vector<LinearUse> linears;
    std::vector<NormUse> norms;
    std::vector<SelectUse> selects;
};

// Records into `capture` every use made on this thread while the scope lives (and grad mode is
// on). Scopes nest: the innermost records.
class CaptureScope {
public:
    explicit CaptureScope(ActivationCapture& capture);
    ~CaptureScope();
    CaptureScope(const CaptureScope&) = delete;
    CaptureScope& operator=(const CaptureScope&) = delete;

private:
    ActivationCapture* previous_;
};

// layer(x), recorded inside a CaptureScope.
at::Tensor apply_linear(torch::nn::LinearImpl& layer, const at::Tensor& x);
at::Tensor apply_norm(torch::nn::LayerNormImpl& layer, const at::Tensor& x);
// where(keep viewed [rows, 1, ...], computed, parameter's prefix of computed's sizes), recorded
// inside a CaptureScope. keep: [rows] bool; computed: [rows, d1, ...]; parameter: [1, D1, ...]
// with Di >= di (a shorter clip reads the first frames of the null condition).
at::Tensor select_parameter(const at::Tensor& keep, const at::Tensor& computed,
                            const at::Tensor& parameter);

}  // namespace sb::model
