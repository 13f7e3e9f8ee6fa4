#include "common/model/capture.h"

#include <torch/torch.h>

namespace sb::model {

namespace {

thread_local ActivationCapture* active_capture = nullptr;

ActivationCapture* recording() {
    return active_capture != nullptr && at::GradMode::is_enabled() ? active_capture : nullptr;
}

}  // namespace

CaptureScope::CaptureScope(ActivationCapture& capture) : previous_(active_capture) {
    active_capture = &capture;
}

CaptureScope::~CaptureScope() { active_capture = previous_; }

at::Tensor apply_linear(torch::nn::LinearImpl& layer, const at::Tensor& x) {
    at::Tensor y = layer.forward(x);
    if (ActivationCapture* capture = recording()) capture->linears.push_back({&layer, x, y});
    return y;
}

at::Tensor apply_norm(torch::nn::LayerNormImpl& layer, const at::Tensor& x) {
    at::Tensor y = layer.forward(x);
    if (ActivationCapture* capture = recording()) capture->norms.push_back({&layer, x, y});
    return y;
}

at::Tensor select_parameter(const at::Tensor& keep, const at::Tensor& computed,
                            const at::Tensor& parameter) {
    TORCH_CHECK(keep.dim() == 1 && keep.size(0) == computed.size(0), "select_parameter: keep ",
                keep.sizes(), " for rows ", computed.sizes());
    std::vector<int64_t> shape(static_cast<size_t>(computed.dim()), 1);
    shape[0] = keep.size(0);
    TORCH_CHECK(parameter.dim() == computed.dim() && parameter.size(0) == 1,
                "select_parameter: parameter ", parameter.sizes(), " for rows ", computed.sizes());
    // A shorter input reads a prefix of the parameter (the null condition of fewer frames).
    at::Tensor prefix = parameter;
    for (int64_t d = 1; d < parameter.dim(); ++d) prefix = prefix.narrow(d, 0, computed.size(d));
    at::Tensor y = at::where(keep.view(shape), computed, prefix);
    if (ActivationCapture* capture = recording()) capture->selects.push_back({parameter, keep, y});
    return y;
}

}  // namespace sb::model
