#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "examples/evaluate/evaluation.h"

using sb::eval::latent_stats;

TEST_CASE("evaluation: latent statistics of white unit noise are mean 0, spread 1, lag-1 0",
          "[examples]") {
    torch::manual_seed(11);
    const auto white = latent_stats(torch::randn({16, 120, 6}));
    CHECK(white.mean_abs_mean < 0.05);
    CHECK(white.rms_std == Approx(1.0).margin(0.03));
    CHECK(white.max_std < 1.06);
    CHECK(std::abs(white.mean_lag1) < 0.03);
}

TEST_CASE("evaluation: latent statistics see a shifted, inflated or smooth channel", "[examples]") {
    torch::manual_seed(12);
    at::Tensor z = torch::randn({16, 120, 6});
    z.select(2, 1).mul_(4.0);  // channel 1: four times the spread
    z.select(2, 2).add_(3.0);  // channel 2: off-centre
    // channel 3: a random walk (each frame close to the last): lag-1 near 1.
    z.select(2, 3).copy_(torch::randn({16, 120}).cumsum(1) * 0.1);
    const auto s = latent_stats(z);
    CHECK(s.max_std_channel == 1);
    CHECK(s.max_std == Approx(4.0).margin(0.2));
    CHECK(s.mean_abs_mean > 0.45);  // 3 / 6 channels, and more
    CHECK(s.max_lag1 > 0.9);
    CHECK_THROWS(latent_stats(torch::randn({2, 1, 3})));
}
