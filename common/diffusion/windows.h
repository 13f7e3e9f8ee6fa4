#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "common/diffusion/ddim.h"

// Motions longer than a model's clip length go through overlapping windows. The windows are
// blended at EVERY denoiser call, not once at the end: the DDIM iterate lives on the whole
// motion, each step's x0 prediction is the per-frame weighted average of the windows'
// predictions, so neighbouring windows agree on the overlap as the sample forms and there is
// no seam to hide afterwards. Ref: Bar-Tal et al., "MultiDiffusion" (ICML 2023).
namespace sb::diffusion {

struct WindowPlan {
    int64_t frames = 0;           // T of the whole motion
    int64_t window = 0;           // frames per window: min(T, model frames)
    std::vector<int64_t> starts;  // first frame of each window, ascending; N = starts.size()
    at::Tensor weights;           // [N, window] float32 blend weights; over the windows covering
                                  // a frame they sum to 1
    int64_t count() const { return static_cast<int64_t>(starts.size()); }
};

// Windows for a motion of `frames` frames and a model of `model_frames`: one window of the whole
// motion when it fits (shorter motions run at their own length: the model's rotary positions
// are relative), otherwise the fewest evenly spaced windows that overlap by at least
// `min_overlap` frames (1 <= min_overlap < model_frames), with linear cross-fades over each
// overlap.
WindowPlan plan_windows(int64_t frames, int64_t model_frames, int64_t min_overlap);

// x: [B, T, D] -> [N * B, window, D], window-major (window n of sample b at n * B + b).
at::Tensor split_windows(const at::Tensor& x, const WindowPlan& plan);
// windows: [N * B, window, D] -> [B, T, D], the per-frame weighted sum. Differentiable.
at::Tensor blend_windows(const at::Tensor& windows, const WindowPlan& plan);

// A whole-motion denoiser from a per-window one: split, predict every window in one batch,
// blend. The window denoiser sees [N * B, window, F].
class WindowedDenoiser : public X0Denoiser {
public:
    WindowedDenoiser(X0Denoiser& window_denoiser, WindowPlan plan)
        : window_denoiser_(window_denoiser), plan_(std::move(plan)) {}
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;
    const WindowPlan& plan() const { return plan_; }

private:
    X0Denoiser& window_denoiser_;
    WindowPlan plan_;
};

}  // namespace sb::diffusion
