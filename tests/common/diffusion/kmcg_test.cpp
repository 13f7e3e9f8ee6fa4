#include "common/diffusion/kmcg.h"

#include <torch/torch.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>
#include <vector>

#include "tests/common/diffusion/test_denoisers.h"

using namespace sb::diffusion;

namespace {

// A small nonlinear x0-predictor mixing features and frames, so its Jacobian is dense:
// f(x, t) = sqrt(ab) x + (1 - ab) * W2 tanh(W1 x + mean_over_frames(W1 x)).
class TinyNet : public X0Denoiser {
public:
    TinyNet(std::vector<double> alpha_bar, int64_t features, torch::Dtype dtype)
        : alpha_bar_(std::move(alpha_bar)) {
        torch::manual_seed(11);
        in_ = torch::nn::Linear(features, 16);
        out_ = torch::nn::Linear(16, features);
        in_->to(dtype);
        out_->to(dtype);
        for (auto& p : in_->parameters()) p.requires_grad_(false);
        for (auto& p : out_->parameters()) p.requires_grad_(false);
    }
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override {
        const double ab = alpha_bar_[static_cast<size_t>(t)];
        at::Tensor h = in_->forward(x_t);
        h = torch::tanh(h + h.mean(/*dim=*/1, /*keepdim=*/true));
        return x_t * std::sqrt(ab) + out_->forward(h) * (1.0 - ab);
    }

private:
    std::vector<double> alpha_bar_;
    torch::nn::Linear in_{nullptr};
    torch::nn::Linear out_{nullptr};
};

// Keyframes at frames 3 and 12 of a 20-frame motion, on the first 4 of 6 channels (the last two
// stand for contact channels, which are never constrained).
KeyframeMeasurement make_measurement(int64_t batch, torch::Dtype dtype) {
    torch::manual_seed(5);
    at::Tensor values = torch::randn({batch, 20, 6}, dtype);
    at::Tensor mask = torch::zeros({1, 20, 6}, dtype);
    for (int64_t frame : {3, 12}) mask.index_put_({0, frame, torch::indexing::Slice(0, 4)}, 1.0);
    return {values, mask};
}

double keyframe_residual(const at::Tensor& x, const KeyframeMeasurement& m) {
    return ((x - m.values) * m.mask).norm().item<double>();
}

}  // namespace

TEST_CASE("kmcg: with alpha = 0 and no projection it equals vanilla DDIM bit for bit",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kFloat);
    const DdimGrid grid = make_ddim_grid(ab, 10).value();
    const auto measurement = make_measurement(2, torch::kFloat);
    const at::Tensor latent = torch::randn({2, 20, 6});
    const at::Tensor vanilla = ddim_decode(net, latent, grid);
    KmcgOptions options{.gradient = true, .project = false, .alpha = 0.0};
    const at::Tensor guided = kmcg_decode(net, latent, grid, measurement, options);
    CHECK(torch::equal(vanilla, guided));
    options.gradient = false;
    CHECK(torch::equal(vanilla, kmcg_decode(net, latent, grid, measurement, options)));
}

TEST_CASE("kmcg: after decoding, the keyframe entries equal the measurement exactly",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kFloat);
    const DdimGrid grid = make_ddim_grid(ab, 8).value();
    const auto measurement = make_measurement(3, torch::kFloat);
    const at::Tensor latent = torch::randn({3, 20, 6});
    const at::Tensor measured = measurement.mask.expand({3, 20, 6}) > 0;
    for (auto noise : {MeasurementNoise::kFresh, MeasurementNoise::kPredicted}) {
        for (int blend : {0, 3, 12}) {
            for (bool gradient : {false, true}) {
                KmcgOptions options{.gradient = gradient,
                                    .project = true,
                                    .alpha = 1.0,
                                    .blend_frames = blend,
                                    .noise = noise};
                const at::Tensor x = kmcg_decode(net, latent, grid, measurement, options);
                CHECK(torch::equal(x.masked_select(measured),
                                   measurement.values.masked_select(measured)));
                // Everything else was generated, not copied.
                CHECK_FALSE(torch::equal(x.masked_select(~measured),
                                         measurement.values.masked_select(~measured)));
            }
        }
    }
}

TEST_CASE(
    "kmcg: a blended projection fades a keyframe into its neighbours instead of a "
    "one-frame jump",
    "[diffusion]") {
    // A model that predicts 0 whatever its input (the worst case: it never follows a keyframe).
    // The last step's x0 is then 0 + the projection's displacement y spread by the kernel, so
    // the output is known in closed form.
    FunctionDenoiser blind([](const at::Tensor& x, int64_t) { return torch::zeros_like(x); });
    const auto ab = sb::test::cosine_alpha_bar();
    const DdimGrid grid = make_ddim_grid(ab, 5).value();
    const auto measurement = make_measurement(1, torch::kDouble);  // keyframes 3 and 12
    const at::Tensor latent = torch::randn({1, 20, 6}, torch::kDouble);
    const int blend = 3;
    auto decode = [&](int b) {
        KmcgOptions options{.gradient = false, .project = true, .blend_frames = b};
        return kmcg_decode(blind, latent, grid, measurement, options);
    };
    const at::Tensor hard = decode(0);
    const at::Tensor soft = decode(blend);
    for (int64_t key : {3, 12}) {
        for (int64_t d = -blend - 1; d <= blend + 1; ++d) {
            const double w = std::abs(d) > blend
                                 ? 0.0
                                 : 0.5 * (1.0 + std::cos(std::numbers::pi * static_cast<double>(d) /
                                                         (blend + 1.0)));
            for (int64_t c = 0; c < 6; ++c) {
                const double measured = c < 4 ? measurement.values[0][key][c].item<double>() : 0.0;
                CHECK(soft[0][key + d][c].item<double>() == Approx(w * measured).margin(1e-12));
                CHECK(hard[0][key + d][c].item<double>() == (d == 0 ? measured : 0.0));
            }
        }
    }
    // The largest frame-to-frame second difference drops (raised cosine over 2 * 3 + 1 frames).
    auto jerkiness = [](const at::Tensor& x) {
        return (x.narrow(1, 2, 18) - 2 * x.narrow(1, 1, 18) + x.narrow(1, 0, 18))
            .abs()
            .max()
            .item<double>();
    };
    CHECK(jerkiness(soft) < 0.4 * jerkiness(hard));
}

TEST_CASE("kmcg: the content weight pulls every frame's measured channels to the measurement",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kFloat);
    const DdimGrid grid = make_ddim_grid(ab, 8).value();
    const auto measurement = make_measurement(2, torch::kFloat);
    const at::Tensor latent = torch::randn({2, 20, 6});
    auto decode = [&](double content) {
        KmcgOptions options{.alpha = 0.5, .blend_frames = 3};
        options.content = content;
        return kmcg_decode(net, latent, grid, measurement, options);
    };
    using torch::indexing::Slice;
    // Frames away from both keyframes (3, 12) and their blends, on the measured channels 0-3.
    std::vector<int64_t> free_frames;
    for (int64_t t = 0; t < 20; ++t) {
        if (std::abs(t - 3) > 3 && std::abs(t - 12) > 3) free_frames.push_back(t);
    }
    const at::Tensor frames = torch::tensor(free_frames);
    auto distance = [&](const at::Tensor& x) {
        return (x - measurement.values)
            .index_select(1, frames)
            .index({Slice(), Slice(), Slice(0, 4)})
            .abs()
            .mean()
            .item<double>();
    };
    const double paper = distance(decode(0.0));
    const double half = distance(decode(0.5));
    const at::Tensor full = decode(1.0);
    INFO("mean distance to y between keyframes: content 0 " << paper << ", 0.5 " << half);
    CHECK(paper > 0.3);  // the paper's KMCG reads y at the keyframes only
    CHECK(half < 0.75 * paper);
    // The whole way: every frame is y on the measured channels, but for the last gradient step.
    CHECK(distance(full) < 0.01 * paper);
    // The contact channels (never measured) are the model's own.
    CHECK((full - measurement.values)
              .index({Slice(), Slice(), Slice(4, 6)})
              .abs()
              .mean()
              .item<double>() > 0.1);
    for (double bad : {-0.5, 1.5}) CHECK_THROWS(decode(bad));
}

TEST_CASE("kmcg: overlapping blends average their keyframes' displacements, never add them",
          "[diffusion]") {
    // Keyframes 3 and 12 with a blend of 12 frames: frames 0 .. 15 lie under both kernels. The
    // blind model's output is the spread displacement itself, so every generated entry must lie
    // between 0 and the measured values of its channel (a sum would overshoot both).
    FunctionDenoiser blind([](const at::Tensor& x, int64_t) { return torch::zeros_like(x); });
    const auto ab = sb::test::cosine_alpha_bar();
    const DdimGrid grid = make_ddim_grid(ab, 5).value();
    auto measurement = make_measurement(1, torch::kDouble);
    // The same value at both keyframes of a channel: without normalisation frame 7 or 8 would
    // get about 1.47 times it.
    for (int64_t c = 0; c < 4; ++c) measurement.values[0][12][c] = measurement.values[0][3][c];
    const at::Tensor latent = torch::randn({1, 20, 6}, torch::kDouble);
    KmcgOptions options{.gradient = false, .project = true, .blend_frames = 12};
    const at::Tensor x = kmcg_decode(blind, latent, grid, measurement, options);
    for (int64_t c = 0; c < 4; ++c) {
        const double v = measurement.values[0][3][c].item<double>();
        for (int64_t f = 0; f < 20; ++f) {
            const double out = x[0][f][c].item<double>();
            CHECK(out >= std::min(0.0, v) - 1e-12);
            CHECK(out <= std::max(0.0, v) + 1e-12);
        }
        // Between the keyframes both kernels weigh more than 1 in total: the mean is v itself.
        CHECK(x[0][7][c].item<double>() == Approx(v).margin(1e-12));
        CHECK(x[0][8][c].item<double>() == Approx(v).margin(1e-12));
    }
}

TEST_CASE("kmcg: the autograd gradient matches finite differences in double", "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kDouble);
    const auto measurement = make_measurement(2, torch::kDouble);
    const at::Tensor x = torch::randn({2, 20, 6}, torch::kDouble);
    const int64_t t = 500;
    const ConstraintGradient g = constraint_gradient(net, x, t, measurement);
    auto residual_norms = [&](const at::Tensor& at_x) {
        torch::NoGradGuard no_grad;
        return ((measurement.values - net.predict_x0(at_x, t)) * measurement.mask)
            .pow(2)
            .sum({1, 2})
            .sqrt();
    };
    CHECK(torch::allclose(g.residual_norm, residual_norms(x), /*rtol=*/1e-12, /*atol=*/0.0));
    torch::manual_seed(3);
    for (int trial = 0; trial < 3; ++trial) {
        const at::Tensor direction = torch::randn_like(x);
        const double h = 1e-6;
        // Per sample: (phi(x + h v) - phi(x - h v)) / 2h == <grad phi, v>.
        const at::Tensor numeric =
            (residual_norms(x + direction * h) - residual_norms(x - direction * h)) / (2.0 * h);
        const at::Tensor analytic = (g.gradient * direction).sum({1, 2});
        INFO("numeric " << numeric << " analytic " << analytic);
        CHECK(torch::allclose(analytic, numeric, /*rtol=*/1e-6, /*atol=*/1e-9));
    }
}

TEST_CASE("kmcg: the same seed gives the same output, another seed another", "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kFloat);
    const DdimGrid grid = make_ddim_grid(ab, 6).value();
    const auto measurement = make_measurement(1, torch::kFloat);
    const at::Tensor latent = torch::randn({1, 20, 6});
    KmcgOptions options{.seed = 42};
    const at::Tensor a = kmcg_decode(net, latent, grid, measurement, options);
    const at::Tensor b = kmcg_decode(net, latent, grid, measurement, options);
    CHECK(torch::equal(a, b));
    options.seed = 43;
    CHECK_FALSE(torch::equal(a, kmcg_decode(net, latent, grid, measurement, options)));
}

TEST_CASE("kmcg: the gradient step alone pulls the decoded keyframes toward the measurement",
          "[diffusion]") {
    const auto ab = sb::test::cosine_alpha_bar();
    TinyNet net(ab, 6, torch::kFloat);
    const DdimGrid grid = make_ddim_grid(ab, 20).value();
    const auto measurement = make_measurement(4, torch::kFloat);
    torch::manual_seed(9);
    const at::Tensor latent = torch::randn({4, 20, 6});
    const double vanilla = keyframe_residual(ddim_decode(net, latent, grid), measurement);
    KmcgOptions options{.gradient = true, .project = false, .alpha = 1.0};
    const double guided =
        keyframe_residual(kmcg_decode(net, latent, grid, measurement, options), measurement);
    INFO("vanilla " << vanilla << " guided " << guided);
    CHECK(guided < 0.9 * vanilla);
}
