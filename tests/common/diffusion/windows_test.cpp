#include "common/diffusion/windows.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/diffusion/schedule.h"

using namespace sb::diffusion;

TEST_CASE("windows: a motion that fits is one window of its own length", "[diffusion]") {
    for (int64_t frames : {8, 59, 60}) {
        const WindowPlan plan = plan_windows(frames, 60, 20);
        CHECK(plan.count() == 1);
        CHECK(plan.window == frames);
        CHECK(torch::equal(plan.weights, torch::ones({1, frames})));
    }
}

TEST_CASE(
    "windows: long motions are covered by evenly spaced overlapping windows whose weights "
    "sum to one",
    "[diffusion]") {
    for (int64_t frames : {61, 100, 151, 260, 1000}) {
        INFO("frames " << frames);
        const WindowPlan plan = plan_windows(frames, 60, 20);
        REQUIRE(plan.count() >= 2);
        CHECK(plan.starts.front() == 0);
        CHECK(plan.starts.back() + plan.window == frames);
        for (size_t k = 1; k < plan.starts.size(); ++k) {
            CHECK(plan.starts[k - 1] + plan.window - plan.starts[k] >= 20);  // overlap
        }
        // Fewest windows: one fewer could not keep the overlap.
        const int64_t n = plan.count();
        if (n > 2) CHECK(static_cast<double>(frames - 60) / static_cast<double>(n - 2) > 40.0);
        const at::Tensor ones = torch::ones({1, frames, 1});
        const at::Tensor coverage = blend_windows(split_windows(ones, plan), plan);
        CHECK(torch::allclose(coverage, ones, /*rtol=*/0.0, /*atol=*/1e-6));
    }
}

TEST_CASE("windows: split then blend returns the motion", "[diffusion]") {
    const at::Tensor x = torch::randn({3, 257, 5});
    const WindowPlan plan = plan_windows(257, 60, 20);
    const at::Tensor windows = split_windows(x, plan);
    CHECK(windows.sizes() == torch::IntArrayRef({3 * plan.count(), 60, 5}));
    CHECK(torch::allclose(blend_windows(windows, plan), x, /*rtol=*/1e-6, /*atol=*/1e-6));
}

TEST_CASE("windows: a long motion's windows join without a jump at the seams", "[diffusion]") {
    // A window denoiser whose windows disagree: each window predicts a smooth curve plus its own
    // offset (window k: +k). Concatenating windows would jump by 1 at every seam; the motion
    // decoded through blended windows must change smoothly.
    const int64_t frames = 300;
    const WindowPlan plan = plan_windows(frames, 60, 20);
    const int64_t batch = 2;
    FunctionDenoiser disagreeing([&](const at::Tensor& x_t, int64_t) {
        const int64_t n = x_t.size(0) / batch;
        const at::Tensor offset = torch::arange(n, torch::kFloat).repeat_interleave(batch);
        return x_t * 0.0 + offset.view({-1, 1, 1});
    });
    WindowedDenoiser windowed(disagreeing, plan);
    const CosineSchedule schedule;
    const DdimGrid grid = make_ddim_grid(schedule.alpha_bars(), 20).value();
    const at::Tensor out = ddim_decode(windowed, torch::randn({batch, frames, 4}), grid);
    const double largest_step =
        (out.narrow(1, 1, frames - 1) - out.narrow(1, 0, frames - 1)).abs().max().item<double>();
    // The offsets climb from 0 to N - 1 over the motion: smoothly, by at most 1 per overlap.
    CHECK(out.select(1, 0).mean().item<double>() == Approx(0.0).margin(1e-5));
    CHECK(out.select(1, frames - 1).mean().item<double>() ==
          Approx(static_cast<double>(plan.count() - 1)).margin(1e-5));
    CHECK(largest_step < 1.5 / 20.0);
}
