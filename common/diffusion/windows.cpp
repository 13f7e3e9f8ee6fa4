#include "common/diffusion/windows.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

namespace sb::diffusion {

WindowPlan plan_windows(int64_t frames, int64_t model_frames, int64_t min_overlap) {
    TORCH_CHECK(frames >= 1 && model_frames >= 2, "windows of ", model_frames, " frames over ",
                frames, " frames");
    TORCH_CHECK(min_overlap >= 1 && min_overlap < model_frames, "window overlap ", min_overlap,
                " outside [1, ", model_frames, ")");
    WindowPlan plan;
    plan.frames = frames;
    plan.window = std::min(frames, model_frames);
    if (frames <= model_frames) {
        plan.starts = {0};
        plan.weights = torch::ones({1, plan.window});
        return plan;
    }
    // N windows of W frames evenly spaced over T overlap by W - (T - W) / (N - 1) >= min_overlap.
    const int64_t w = model_frames;
    const int64_t stride_max = w - min_overlap;
    const int64_t n = 1 + (frames - w + stride_max - 1) / stride_max;
    for (int64_t k = 0; k < n; ++k) {
        plan.starts.push_back(static_cast<int64_t>(
            std::llround(static_cast<double>(k) * static_cast<double>(frames - w) /
                         static_cast<double>(n - 1))));
    }
    // Each window ramps in over its overlap with the previous window and out over its overlap
    // with the next one; normalising per frame turns the ramps into cross-fades.
    std::vector<float> raw(static_cast<size_t>(n * w), 1.0f);
    std::vector<double> total(static_cast<size_t>(frames), 0.0);
    for (int64_t k = 0; k < n; ++k) {
        const int64_t s = plan.starts[static_cast<size_t>(k)];
        for (int64_t i = 0; i < w; ++i) {
            double weight = 1.0;
            if (k > 0) {
                const double overlap =
                    static_cast<double>(plan.starts[static_cast<size_t>(k - 1)] + w - s);
                weight = std::min(weight, (static_cast<double>(i) + 0.5) / overlap);
            }
            if (k + 1 < n) {
                const double overlap =
                    static_cast<double>(s + w - plan.starts[static_cast<size_t>(k + 1)]);
                weight = std::min(weight, (static_cast<double>(w - i) - 0.5) / overlap);
            }
            raw[static_cast<size_t>(k * w + i)] = static_cast<float>(weight);
            total[static_cast<size_t>(s + i)] += weight;
        }
    }
    for (int64_t k = 0; k < n; ++k) {
        const int64_t s = plan.starts[static_cast<size_t>(k)];
        for (int64_t i = 0; i < w; ++i) {
            raw[static_cast<size_t>(k * w + i)] = static_cast<float>(
                raw[static_cast<size_t>(k * w + i)] / total[static_cast<size_t>(s + i)]);
        }
    }
    plan.weights = torch::tensor(raw).view({n, w});
    return plan;
}

at::Tensor split_windows(const at::Tensor& x, const WindowPlan& plan) {
    TORCH_CHECK(x.dim() == 3 && x.size(1) == plan.frames, "expected [B, ", plan.frames,
                ", D] for these windows, got ", x.sizes());
    if (plan.count() == 1 && plan.window == plan.frames) return x;
    std::vector<at::Tensor> parts;
    parts.reserve(plan.starts.size());
    for (int64_t s : plan.starts) parts.push_back(x.narrow(/*dim=*/1, s, plan.window));
    return torch::cat(parts, /*dim=*/0);  // [N * B, W, D]
}

at::Tensor blend_windows(const at::Tensor& windows, const WindowPlan& plan) {
    TORCH_CHECK(
        windows.dim() == 3 && windows.size(1) == plan.window && windows.size(0) % plan.count() == 0,
        "expected [N * B, ", plan.window, ", D] windows for N = ", plan.count(), ", got ",
        windows.sizes());
    if (plan.count() == 1 && plan.window == plan.frames) return windows;
    const int64_t batch = windows.size(0) / plan.count();
    const at::Tensor weights = plan.weights.to(windows.scalar_type());
    at::Tensor out;
    for (int64_t k = 0; k < plan.count(); ++k) {
        const int64_t s = plan.starts[static_cast<size_t>(k)];
        // [B, W, D] weighted, then padded to [B, T, D] (pad order: last dim first).
        at::Tensor part = windows.narrow(0, k * batch, batch) * weights[k].view({1, -1, 1});
        part = torch::constant_pad_nd(part, {0, 0, s, plan.frames - s - plan.window});
        out = out.defined() ? out + part : part;
    }
    return out;
}

at::Tensor WindowedDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    return blend_windows(window_denoiser_.predict_x0(split_windows(x_t, plan_), t), plan_);
}

}  // namespace sb::diffusion
