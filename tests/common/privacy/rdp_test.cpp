#include "common/privacy/rdp.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

using namespace sb;
using privacy::epsilon_for;

// Reference numbers: Opacus (github.com/pytorch/opacus), opacus/tests/accountants_test.py and
// the example in opacus/accountants/analysis/rdp.py. Opacus' default orders are a subset of
// ours (ours add 1.25, 1.75, 64, 128, 256, 512), which cannot raise epsilon and does not move
// these optima.
TEST_CASE("rdp: epsilon of q = 0.04, sigma = 1.5, 2250 steps matches Opacus", "[privacy]") {
    CHECK(epsilon_for(0.04, 1.5, 2250, 1e-5) == Approx(7.32911117143).epsilon(0.01));
}

TEST_CASE("rdp: the composed example of Opacus' documentation gives 0.336 at order 23",
          "[privacy]") {
    std::vector<double> orders;
    for (int a = 2; a <= 32; ++a) orders.push_back(a);
    privacy::RdpAccountant accountant(orders);
    accountant.step(1e-5, 1.0, 10);
    accountant.step(1e-4, 3.0, 4);
    const privacy::PrivacySpent spent = accountant.spent(1e-5);
    CHECK(spent.epsilon == Approx(0.336).epsilon(0.01));
    CHECK(spent.order == 23);
}

TEST_CASE("rdp: the noise multiplier search matches Opacus' get_noise_multiplier", "[privacy]") {
    // Opacus stops its search within 0.01 of the target epsilon; both are within 1 %.
    auto sigma_epochs = privacy::noise_multiplier_for(8, 1e-5, 0.04, 2250);
    REQUIRE(sigma_epochs.ok());
    CHECK(*sigma_epochs == Approx(1.416).epsilon(0.01));
    auto sigma_steps = privacy::noise_multiplier_for(8, 1e-5, 0.04, 2000);
    REQUIRE(sigma_steps.ok());
    CHECK(*sigma_steps == Approx(1.3562).epsilon(0.01));
    // The found sigma meets the target, and 1 % less noise would not.
    CHECK(epsilon_for(0.04, *sigma_steps, 2000, 1e-5) <= 8.0);
    CHECK(epsilon_for(0.04, *sigma_steps * 0.99, 2000, 1e-5) > 8.0);
}

TEST_CASE("rdp: epsilon rises with steps and falls with noise", "[privacy]") {
    double previous = 0;
    for (int64_t steps : {1, 10, 100, 1000, 10000}) {
        const double epsilon = epsilon_for(0.01, 1.0, steps, 1e-5);
        CHECK(epsilon > previous);
        previous = epsilon;
    }
    previous = INFINITY;
    for (double sigma : {0.5, 0.8, 1.0, 2.0, 5.0, 20.0}) {
        const double epsilon = epsilon_for(0.01, sigma, 1000, 1e-5);
        CHECK(epsilon < previous);
        previous = epsilon;
    }
    // And with the sample rate.
    CHECK(epsilon_for(0.02, 1.0, 1000, 1e-5) > epsilon_for(0.01, 1.0, 1000, 1e-5));
}

TEST_CASE("rdp: the fractional-order series agrees with the integer-order sum", "[privacy]") {
    for (double q : {0.001, 0.01, 0.1, 0.5}) {
        for (double sigma : {0.7, 1.0, 2.0}) {
            for (double order : {2.0, 3.0, 8.0}) {
                const double integer = privacy::sampled_gaussian_rdp(q, sigma, order);
                const double near = privacy::sampled_gaussian_rdp(q, sigma, order + 1e-7);
                INFO("q " << q << " sigma " << sigma << " order " << order);
                CHECK(near == Approx(integer).epsilon(1e-4));
            }
        }
    }
}

TEST_CASE("rdp: full batches give the Gaussian mechanism's alpha / 2 sigma^2", "[privacy]") {
    CHECK(privacy::sampled_gaussian_rdp(1.0, 2.0, 5.0) == Approx(5.0 / 8.0));
    CHECK(privacy::sampled_gaussian_rdp(0.0, 2.0, 5.0) == 0.0);
    CHECK(std::isinf(privacy::sampled_gaussian_rdp(0.1, 0.0, 5.0)));
    // Subsampling only helps.
    CHECK(privacy::sampled_gaussian_rdp(0.1, 2.0, 5.0) <
          privacy::sampled_gaussian_rdp(1.0, 2.0, 5.0));
}

TEST_CASE("rdp: the accountant merges equal phases and restores its history", "[privacy]") {
    privacy::RdpAccountant accountant;
    for (int i = 0; i < 50; ++i) accountant.step(0.05, 1.2);
    accountant.step(0.05, 2.0, 10);
    REQUIRE(accountant.history().size() == 2);
    CHECK(accountant.steps() == 60);
    const double epsilon = accountant.spent(1e-5).epsilon;
    CHECK(accountant.spent_after(0.05, 2.0, 1, 1e-5).epsilon > epsilon);

    privacy::RdpAccountant restored;
    REQUIRE(restored.set_history(accountant.history()).ok());
    CHECK(restored.spent(1e-5).epsilon == epsilon);
    CHECK_FALSE(restored.set_history({{1.5, 1.0, 3}}).ok());
}

TEST_CASE("rdp: an epsilon the order grid cannot certify is refused with the reason", "[privacy]") {
    auto tiny = privacy::noise_multiplier_for(1e-4, 1e-5, 0.01, 1000);
    REQUIRE_FALSE(tiny.ok());
    CHECK(tiny.status().message().find("cannot be met") != std::string::npos);
    CHECK_FALSE(privacy::noise_multiplier_for(1.0, 0.0, 0.01, 1000).ok());
}
