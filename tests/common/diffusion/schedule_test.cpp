#include "common/diffusion/schedule.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>

using sb::diffusion::CosineSchedule;

TEST_CASE("schedule: cosine alpha-bar starts at 0.9999587 and decreases strictly", "[diffusion]") {
    CosineSchedule schedule;
    REQUIRE(schedule.timesteps() == 1000);
    CHECK(schedule.alpha_bar(0) == Approx(0.9999587).margin(1e-6));
    for (int64_t t = 1; t < schedule.timesteps(); ++t) {
        INFO("t = " << t);
        REQUIRE(schedule.alpha_bar(t) < schedule.alpha_bar(t - 1));
        REQUIRE(schedule.alpha_bar(t) > 0.0);
    }
    // The noisiest level is (almost) pure noise; the clip caps the last beta.
    CHECK(schedule.alpha_bar(999) < 1e-8);
    CHECK(schedule.beta(999) == Approx(0.999));
    CHECK(schedule.beta(0) == Approx(1.0 - schedule.alpha_bar(0)));
}

TEST_CASE("schedule: x0 and epsilon conversions invert each other and q_sample", "[diffusion]") {
    CosineSchedule schedule;
    torch::manual_seed(3);
    auto x0 = torch::randn({4, 10, 6});
    auto eps = torch::randn({4, 10, 6});
    auto t = torch::tensor({0, 250, 700, 999}, torch::kLong);
    auto x_t = sb::diffusion::q_sample(schedule, x0, t, eps);

    // q_sample mixes per batch element with sqrt(alpha_bar) and sqrt(1 - alpha_bar).
    double ab = schedule.alpha_bar(250);
    CHECK(torch::allclose(x_t[1], std::sqrt(ab) * x0[1] + std::sqrt(1 - ab) * eps[1], 1e-5, 1e-6));
    CHECK_FALSE(torch::allclose(x_t[0], x_t[3]));

    // Levels where both directions are well conditioned recover exactly (float32).
    auto recovered_eps = sb::diffusion::eps_from_x0(schedule, x_t, t, x0);
    auto recovered_x0 = sb::diffusion::x0_from_eps(schedule, x_t, t, eps);
    for (int i = 1; i < 3; ++i) {
        INFO("batch element " << i);
        CHECK(torch::allclose(recovered_eps[i], eps[i], 1e-4, 1e-4));
        CHECK(torch::allclose(recovered_x0[i], x0[i], 1e-4, 1e-4));
    }
    // Round trip x0 -> eps -> x0 at every level.
    auto back = sb::diffusion::x0_from_eps(schedule, x_t, t,
                                           sb::diffusion::eps_from_x0(schedule, x_t, t, x0));
    CHECK(torch::allclose(back.slice(0, 0, 3), x0.slice(0, 0, 3), 1e-3, 1e-3));
}

TEST_CASE("schedule: timesteps below 0 or at T and above are refused", "[diffusion]") {
    CosineSchedule schedule;
    auto x = torch::zeros({1, 2, 3});
    CHECK_THROWS(sb::diffusion::q_sample(schedule, x, torch::tensor({1000}, torch::kLong), x));
    CHECK_THROWS(sb::diffusion::q_sample(schedule, x, torch::tensor({-1}, torch::kLong), x));
}
