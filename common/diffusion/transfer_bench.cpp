#include "common/diffusion/transfer_bench.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "common/diffusion/bridge.h"
#include "common/diffusion/keyframes.h"
#include "common/diffusion/schedule.h"

namespace sb::diffusion {
namespace {

template <typename F>
double median_ms(int repeats, F&& run) {
    run();  // warm-up: allocator, OpenBLAS buffers
    std::vector<double> ms;
    for (int r = 0; r < repeats; ++r) {
        const auto start = std::chrono::steady_clock::now();
        run();
        ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
    }
    std::sort(ms.begin(), ms.end());
    return ms[ms.size() / 2];
}

}  // namespace

Result<TransferBench> bench_transfer(model::Denoiser denoiser, int steps, int repeats) {
    if (repeats < 1) return Status::invalid_argument("bench repeats must be >= 1");
    const CosineSchedule schedule;
    SB_ASSIGN_OR_RETURN(DdimGrid grid, make_ddim_grid(schedule.alpha_bars(), steps));
    const auto& config = denoiser->config();
    const int64_t frames = config.frames;
    torch::NoGradGuard no_grad;
    torch::manual_seed(0);
    const at::Tensor x0 = torch::randn({1, frames, config.feature_dim});
    const at::Tensor condition = torch::randn({1, frames, config.condition_dim});
    // K = 5 per 150 frames, evenly spread: the cost does not depend on where they are.
    const int keys = keyframe_count(static_cast<size_t>(frames), {});
    at::Tensor mask = torch::zeros({1, frames, config.feature_dim});
    for (int k = 0; k < keys; ++k) mask[0][(2 * k + 1) * frames / (2 * keys)].fill_(1.0);
    const KeyframeMeasurement measurement{x0, mask};
    const WindowPlan plan = plan_windows(frames, frames, std::max<int64_t>(1, frames / 3));

    TransferBench bench;
    bench.frames = frames;
    bench.steps = steps;
    at::Tensor latent;
    bench.encode_ms = median_ms(repeats, [&] {
        CachedModelDenoiser cached(denoiser, condition, grid);
        WindowedDenoiser windowed(cached, plan);
        latent = ddim_invert(windowed, x0, grid);
    });
    bench.decode_vanilla_ms = median_ms(repeats, [&] {
        CachedModelDenoiser cached(denoiser, condition, grid);
        WindowedDenoiser windowed(cached, plan);
        (void)ddim_decode(windowed, latent, grid);
    });
    bench.decode_kmcg_ms = median_ms(repeats, [&] {
        CachedModelDenoiser cached(denoiser, condition, grid);
        WindowedDenoiser windowed(cached, plan);
        (void)kmcg_decode(windowed, latent, grid, measurement, KmcgOptions{});
    });
    return bench;
}

}  // namespace sb::diffusion
