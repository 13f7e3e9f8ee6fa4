#include "site_trainer/dp_sgd.h"

#include <torch/torch.h>

#include <map>

namespace sb::site {

namespace {

// [rows, ..., W] -> [units, rows / units * ..., W].
at::Tensor by_unit(const at::Tensor& x, int64_t units) {
    TORCH_CHECK(x.dim() >= 2 && x.size(0) % units == 0, "per-unit gradients: rows ", x.sizes(),
                " do not split into ", units, " units");
    return x.reshape({units, -1, x.size(-1)});
}

// LayerNorm's normalized input over the last dim (biased variance, as the layer computes it).
at::Tensor normalized(const at::Tensor& x, double eps) {
    at::Tensor mean = x.mean(/*dim=*/-1, /*keepdim=*/true);
    at::Tensor var = (x - mean).pow(2).mean(/*dim=*/-1, /*keepdim=*/true);
    return (x - mean) * at::rsqrt(var + eps);
}

// ||sum_t g_t a_t^T||^2 per unit: a [U, N, in], g [U, N, out] -> [U] float64.
at::Tensor weight_norms_squared(const at::Tensor& a, const at::Tensor& g) {
    const int64_t units = a.size(0), n = a.size(1), in = a.size(2), out = g.size(2);
    const bool ghost = n * (in + out) < in * out;
    std::vector<double> result(static_cast<size_t>(units));
    // One GEMM per unit: this build's batched GEMM is far slower than a loop (attention.h).
    for (int64_t u = 0; u < units; ++u) {
        at::Tensor au = a[u], gu = g[u];
        double value;
        if (ghost) {
            value = (au.mm(au.t()) * gu.mm(gu.t())).sum().item<double>();
        } else {
            value = gu.t().mm(au).pow(2).sum().item<double>();
        }
        result[static_cast<size_t>(u)] = value;
    }
    return torch::tensor(result, torch::kDouble);
}

at::Tensor sum_squares_per_unit(const at::Tensor& x) {  // [U, ...] -> [U] float64
    return x.reshape({x.size(0), -1}).to(torch::kDouble).pow(2).sum(/*dim=*/1);
}

}  // namespace

PerUnitGradients::PerUnitGradients(const model::ActivationCapture& capture,
                                   const at::Tensor& unit_loss_sum, int64_t units)
    : units_(units) {
    TORCH_CHECK(units >= 1, "per-unit gradients need at least one unit");
    TORCH_CHECK(unit_loss_sum.numel() == 1, "per-unit gradients need a scalar loss, got ",
                unit_loss_sum.sizes());
    std::vector<at::Tensor> outputs;
    for (const auto& use : capture.linears) outputs.push_back(use.output);
    for (const auto& use : capture.norms) outputs.push_back(use.output);
    for (const auto& use : capture.selects) outputs.push_back(use.output);
    const std::vector<at::Tensor> gradients =
        torch::autograd::grad({unit_loss_sum}, outputs, /*grad_outputs=*/{},
                              /*retain_graph=*/false, /*create_graph=*/false,
                              /*allow_unused=*/true);
    torch::NoGradGuard no_grad;
    auto gradient_of = [&](size_t i) {
        return gradients[i].defined() ? gradients[i] : torch::zeros_like(outputs[i]);
    };

    // Group the uses by layer (a layer used twice, like the memory norm on condition and time
    // tokens, sums both uses' contributions: its tokens are concatenated).
    size_t index = 0;
    std::map<const void*, std::pair<std::vector<at::Tensor>, std::vector<at::Tensor>>> linear_parts;
    std::vector<torch::nn::LinearImpl*> linear_order;
    for (const auto& use : capture.linears) {
        auto& parts = linear_parts[use.layer];
        if (parts.first.empty()) linear_order.push_back(use.layer);
        parts.first.push_back(by_unit(use.input.detach(), units));
        parts.second.push_back(by_unit(gradient_of(index++), units));
    }
    for (auto* layer : linear_order) {
        auto& parts = linear_parts[layer];
        linears_.push_back(
            {layer, at::cat(parts.first, /*dim=*/1), at::cat(parts.second, /*dim=*/1)});
    }
    std::map<const void*, std::pair<std::vector<at::Tensor>, std::vector<at::Tensor>>> norm_parts;
    std::vector<torch::nn::LayerNormImpl*> norm_order;
    for (const auto& use : capture.norms) {
        TORCH_CHECK(use.layer->options.normalized_shape().size() == 1,
                    "per-unit gradients support LayerNorm over the last dim only");
        auto& parts = norm_parts[use.layer];
        if (parts.first.empty()) norm_order.push_back(use.layer);
        parts.first.push_back(
            by_unit(normalized(use.input.detach(), use.layer->options.eps()), units));
        parts.second.push_back(by_unit(gradient_of(index++), units));
    }
    for (auto* layer : norm_order) {
        auto& parts = norm_parts[layer];
        norm_groups_.push_back(
            {layer, at::cat(parts.first, /*dim=*/1), at::cat(parts.second, /*dim=*/1)});
    }
    std::map<const void*, size_t> select_index;
    for (const auto& use : capture.selects) {
        at::Tensor gradient = gradient_of(index++);  // [rows, ...]
        std::vector<int64_t> mask_shape(static_cast<size_t>(gradient.dim()), 1);
        mask_shape[0] = gradient.size(0);
        at::Tensor taken = gradient * use.keep.logical_not().view(mask_shape).to(gradient.dtype());
        std::vector<int64_t> unit_shape = gradient.sizes().vec();
        unit_shape[0] = -1;
        unit_shape.insert(unit_shape.begin(), units);
        at::Tensor per_unit = taken.reshape(unit_shape).sum(/*dim=*/1);  // [U, ...]
        const void* key = use.parameter.unsafeGetTensorImpl();
        auto it = select_index.find(key);
        if (it == select_index.end()) {
            select_index[key] = selects_.size();
            selects_.push_back({use.parameter, per_unit});
        } else {
            selects_[it->second].per_unit = selects_[it->second].per_unit + per_unit;
        }
    }

    norms_ = torch::zeros({units}, torch::kDouble);
    for (const auto& group : linears_) {
        norms_ += weight_norms_squared(group.input, group.gradient);
        if (group.layer->bias.defined())
            norms_ += sum_squares_per_unit(group.gradient.sum(/*dim=*/1));
    }
    for (const auto& group : norm_groups_) {
        if (group.layer->weight.defined()) {
            norms_ += sum_squares_per_unit((group.gradient * group.normalized).sum(/*dim=*/1));
        }
        if (group.layer->bias.defined())
            norms_ += sum_squares_per_unit(group.gradient.sum(/*dim=*/1));
    }
    for (const auto& group : selects_) norms_ += sum_squares_per_unit(group.per_unit);
    norms_ = norms_.sqrt();
}

void PerUnitGradients::write_weighted_sum(const at::Tensor& weights) const {
    TORCH_CHECK(weights.dim() == 1 && weights.size(0) == units_, "expected weights [", units_,
                "], got ", weights.sizes());
    torch::NoGradGuard no_grad;
    auto set_grad = [](const at::Tensor& parameter, const at::Tensor& value) {
        parameter.mutable_grad() =
            value.reshape(parameter.sizes()).to(parameter.dtype()).contiguous();
    };
    for (const auto& group : linears_) {
        at::Tensor w = weights.to(group.gradient.dtype()).view({units_, 1, 1});
        at::Tensor weighted = group.gradient * w;  // [U, N, out]
        const int64_t in = group.input.size(2), out = weighted.size(2);
        set_grad(group.layer->weight,
                 weighted.reshape({-1, out}).t().mm(group.input.reshape({-1, in})));
        if (group.layer->bias.defined())
            set_grad(group.layer->bias, weighted.sum(std::vector<int64_t>{0, 1}));
    }
    for (const auto& group : norm_groups_) {
        at::Tensor w = weights.to(group.gradient.dtype()).view({units_, 1, 1});
        at::Tensor weighted = group.gradient * w;
        if (group.layer->weight.defined()) {
            set_grad(group.layer->weight,
                     (weighted * group.normalized).sum(std::vector<int64_t>{0, 1}));
        }
        if (group.layer->bias.defined())
            set_grad(group.layer->bias, weighted.sum(std::vector<int64_t>{0, 1}));
    }
    for (const auto& group : selects_) {
        std::vector<int64_t> shape(static_cast<size_t>(group.per_unit.dim()), 1);
        shape[0] = units_;
        at::Tensor w = weights.to(group.per_unit.dtype()).view(shape);
        at::Tensor sum = (group.per_unit * w).sum(/*dim=*/0, /*keepdim=*/true);  // [1, ...]
        // The use may have read a prefix of the parameter (fewer frames than the model's).
        at::Tensor full = torch::zeros_like(group.parameter);
        at::Tensor target = full;
        for (int64_t d = 1; d < sum.dim(); ++d) target = target.narrow(d, 0, sum.size(d));
        target.copy_(sum);
        set_grad(group.parameter, full);
    }
}

std::vector<at::Tensor> PerUnitGradients::parameters() const {
    std::vector<at::Tensor> result;
    for (const auto& group : linears_) {
        result.push_back(group.layer->weight);
        if (group.layer->bias.defined()) result.push_back(group.layer->bias);
    }
    for (const auto& group : norm_groups_) {
        if (group.layer->weight.defined()) result.push_back(group.layer->weight);
        if (group.layer->bias.defined()) result.push_back(group.layer->bias);
    }
    for (const auto& group : selects_) result.push_back(group.parameter);
    return result;
}

at::Tensor clip_factors(const at::Tensor& norms, double clip_norm) {
    return (clip_norm / norms.clamp_min(clip_norm)).to(torch::kFloat);
}

}  // namespace sb::site
