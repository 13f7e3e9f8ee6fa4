#include "common/diffusion/ddim.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <vector>

#include "tests/common/diffusion/test_denoisers.h"

using namespace sb::diffusion;

namespace {

double max_abs_diff(const at::Tensor& a, const at::Tensor& b) {
    return (a - b).abs().max().item<double>();
}

}  // namespace

TEST_CASE("ddim: the grid ends at the last diffusion time and visits every one at S = T",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    const DdimGrid g50 = make_ddim_grid(ab, 50).value();
    REQUIRE(g50.steps() == 50);
    CHECK(g50.timesteps.front() == 19);
    CHECK(g50.timesteps.back() == 999);
    for (size_t i = 1; i < g50.timesteps.size(); ++i)
        CHECK(g50.timesteps[i] - g50.timesteps[i - 1] == 20);
    REQUIRE(g50.alpha_bar.size() == 51);
    CHECK(g50.alpha_bar[0] == 1.0);
    CHECK(g50.alpha_bar[50] == ab[999]);
    const DdimGrid full = make_ddim_grid(ab, 1000).value();
    for (int t = 0; t < 1000; ++t) CHECK(full.timesteps[static_cast<size_t>(t)] == t);
    CHECK(make_ddim_grid(ab, 1).value().timesteps == std::vector<int64_t>{999});
    CHECK_FALSE(make_ddim_grid(ab, 0).ok());
    CHECK_FALSE(make_ddim_grid(ab, 1001).ok());
    std::vector<double> rising = {0.9, 0.95};
    CHECK_FALSE(make_ddim_grid(rising, 1).ok());
}

TEST_CASE(
    "ddim: encode then decode returns the input for any step count when the denoiser "
    "ignores its input",
    "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    torch::manual_seed(1);
    const at::Tensor x0 = torch::randn({2, 30, 5}, torch::kDouble);
    for (int steps : {1, 2, 7, 50, 333, 1000}) {
        const DdimGrid grid = make_ddim_grid(ab, steps).value();
        INFO("steps " << steps);
        // An oracle x0-predictor that ignores x_t and returns the clean sample.
        FunctionDenoiser oracle([&](const at::Tensor&, int64_t) { return x0; });
        const at::Tensor latent = ddim_invert(oracle, x0, grid);
        CHECK(max_abs_diff(ddim_decode(oracle, latent, grid), x0) < 1e-6);

        // A denoiser whose noise estimate ignores x_t: decoding must retrace inversion level by
        // level (any off-by-one between the two directions breaks this), for any x0.
        const at::Tensor eps = torch::randn({2, 30, 5}, torch::kDouble);
        sb::test::FixedNoiseDenoiser fixed(ab, eps);
        std::vector<at::Tensor> forward(static_cast<size_t>(steps) + 1);
        forward[0] = x0;
        const at::Tensor z = ddim_invert(fixed, x0, grid, [&](int level, const at::Tensor& x) {
            forward[static_cast<size_t>(level)] = x;
        });
        // The latent is the forward process at tau_S with that noise.
        CHECK(max_abs_diff(z, x0 * std::sqrt(grid.alpha_bar.back()) +
                                  eps * std::sqrt(1.0 - grid.alpha_bar.back())) < 1e-9);
        double worst = 0.0;
        const at::Tensor back = ddim_decode(fixed, z, grid, [&](int level, const at::Tensor& x) {
            worst = std::max(worst, max_abs_diff(x, forward[static_cast<size_t>(level)]));
        });
        CHECK(worst < 1e-6);
        CHECK(max_abs_diff(back, x0) < 1e-6);
    }
}

TEST_CASE("ddim: with an exact Gaussian denoiser the round-trip error falls as steps grow",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    const double mu = 0.5;
    const double sigma = 2.0;
    sb::test::GaussianDenoiser gaussian(ab, mu, sigma);
    torch::manual_seed(2);
    const at::Tensor x0 = torch::randn({4, 20, 3}, torch::kDouble) * sigma + mu;
    std::vector<double> errors;
    for (int steps : {5, 20, 100, 500}) {
        const DdimGrid grid = make_ddim_grid(ab, steps).value();
        const at::Tensor latent = ddim_invert(gaussian, x0, grid);
        // The latent of N(mu, sigma^2) data is ~N(0, 1): the bridge's shared space.
        // At few steps the discretisation error near t = T (where alpha_bar falls by orders of
        // magnitude per step) still shows in the latent.
        if (steps >= 100) CHECK(latent.std().item<double>() == Approx(1.0).epsilon(0.15));
        const at::Tensor back = ddim_decode(gaussian, latent, grid);
        errors.push_back((back - x0).abs().mean().item<double>() / sigma);
    }
    INFO("relative errors " << errors[0] << " " << errors[1] << " " << errors[2] << " "
                            << errors[3]);
    for (size_t i = 1; i < errors.size(); ++i) CHECK(errors[i] < 0.7 * errors[i - 1]);
    CHECK(errors.back() < 0.01);
}

TEST_CASE("ddim: float32 samples stay float32 and finite through 50 steps", "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    sb::test::GaussianDenoiser gaussian(ab, 0.0, 1.0);
    const DdimGrid grid = make_ddim_grid(ab, 50).value();
    const at::Tensor x0 = torch::randn({1, 150, 8});
    const at::Tensor latent = ddim_invert(gaussian, x0, grid);
    CHECK(latent.scalar_type() == torch::kFloat);
    const at::Tensor back = ddim_decode(gaussian, latent, grid);
    CHECK(torch::isfinite(back).all().item<bool>());
    CHECK(max_abs_diff(back, x0) < 0.05);
}

TEST_CASE(
    "ddim: inversion from a level continues the trajectory inversion from the clean "
    "sample passes through there",
    "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    const DdimGrid grid = make_ddim_grid(ab, 20).value();
    torch::manual_seed(3);
    const at::Tensor x0 = torch::randn({2, 16, 4}, torch::kDouble);
    // A denoiser whose prediction depends on its input and time, so every step matters.
    FunctionDenoiser shrink([](const at::Tensor& x, int64_t t) {
        return x * (0.5 + 0.4 * std::cos(static_cast<double>(t) * 0.003));
    });
    std::vector<at::Tensor> levels(21);
    const at::Tensor z = ddim_invert(shrink, x0, grid, [&](int level, const at::Tensor& x) {
        levels[static_cast<size_t>(level)] = x;
    });
    for (int start : {1, 7, 19}) {
        INFO("start level " << start);
        CHECK(max_abs_diff(
                  ddim_invert_from(shrink, levels[static_cast<size_t>(start)], start, grid), z) <
              1e-12);
    }
    // From level S there is nothing left to do; level 0 is plain inversion.
    CHECK(max_abs_diff(ddim_invert_from(shrink, z, 20, grid), z) == 0.0);
    CHECK(max_abs_diff(ddim_invert_from(shrink, x0, 0, grid), z) == 0.0);
    CHECK_THROWS(ddim_invert_from(shrink, x0, 21, grid));
    CHECK_THROWS(ddim_invert_from(shrink, x0, -1, grid));
}

TEST_CASE("ddim: a noise time maps to the highest grid level at or below it", "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    const DdimGrid g20 = make_ddim_grid(ab, 20).value();  // 49, 99, ..., 999
    CHECK(grid_level_at_or_below(g20, 0) == 0);
    CHECK(grid_level_at_or_below(g20, 48) == 0);
    CHECK(grid_level_at_or_below(g20, 49) == 1);
    CHECK(grid_level_at_or_below(g20, 150) == 3);
    CHECK(grid_level_at_or_below(g20, 999) == 20);
    const DdimGrid g100 = make_ddim_grid(ab, 100).value();  // 9, 19, ..., 999
    CHECK(grid_level_at_or_below(g100, 150) == 15);
}
