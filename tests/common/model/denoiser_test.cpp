#include "common/model/denoiser.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>

using sb::model::DenoiserConfig;

namespace {

DenoiserConfig tiny_config() {
    auto config = sb::model::preset_config("tiny", /*feature_dim=*/20, /*condition_dim=*/3);
    REQUIRE(config.ok());
    return *config;
}

struct Inputs {
    at::Tensor x_t, t, cond;
};

Inputs random_inputs(const DenoiserConfig& config, int64_t batch, int64_t frames) {
    return {torch::randn({batch, frames, config.feature_dim}),
            torch::randint(0, 1000, {batch}, torch::kLong),
            torch::randn({batch, frames, config.condition_dim})};
}

}  // namespace

TEST_CASE("denoiser: parameters are exactly the expected tensors of every preset", "[model]") {
    for (const std::string& preset : sb::model::preset_names()) {
        INFO(preset);
        auto config = sb::model::preset_config(preset, 137, 3);
        REQUIRE(config.ok());
        sb::model::Denoiser model(*config);
        CHECK(sb::model::parameter_shapes(*model) == sb::model::expected_tensors(*config));
    }
    // The small preset is the size of the PyTorch reference (~2.0 M parameters).
    auto small = sb::model::preset_config("small", 137, 3);
    REQUIRE(small.ok());
    CHECK(sb::model::parameter_count(*small) == Approx(2.0e6).epsilon(0.03));
}

TEST_CASE("denoiser: output has the input's shape and eval mode is deterministic", "[model]") {
    torch::manual_seed(0);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    torch::NoGradGuard no_grad;
    auto in = random_inputs(config, 3, 40);
    auto first = model(in.x_t, in.t, in.cond);
    auto second = model(in.x_t, in.t, in.cond);
    CHECK(first.sizes() == in.x_t.sizes());
    CHECK(torch::isfinite(first).all().item<bool>());
    CHECK(torch::equal(first, second));

    // Each batch element is computed on its own.
    auto alone = model(in.x_t.slice(0, 1, 2), in.t.slice(0, 1, 2), in.cond.slice(0, 1, 2));
    CHECK(torch::allclose(alone, first.slice(0, 1, 2), 1e-5, 1e-5));

    // Training mode applies dropout: outputs differ between calls.
    model->train();
    auto noisy = model(in.x_t, in.t, in.cond);
    CHECK_FALSE(torch::allclose(noisy, first));
}

TEST_CASE("denoiser: inputs of the wrong shape are refused with the shape in the message",
          "[model]") {
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    auto in = random_inputs(config, 2, 30);
    CHECK_THROWS_WITH(model(in.x_t.slice(2, 0, 5), in.t, in.cond), Catch::Contains("[2, 30, 5]"));
    CHECK_THROWS(model(in.x_t, in.t.to(torch::kFloat), in.cond));
    auto too_long = random_inputs(config, 1, config.frames + 1);
    CHECK_THROWS_WITH(model(too_long.x_t, too_long.t, too_long.cond), Catch::Contains("frames"));
}

TEST_CASE("denoiser: the cached forward equals the uncached forward", "[model]") {
    torch::manual_seed(1);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    torch::NoGradGuard no_grad;
    const std::vector<int64_t> grid = {999, 979, 500, 20, 0};
    for (int64_t batch : {1, 2}) {
        INFO("batch " << batch);
        auto in = random_inputs(config, batch, config.frames);
        auto cache = model->prepare(in.cond, grid);
        REQUIRE(cache.steps.size() == grid.size());
        for (size_t i = 0; i < grid.size(); ++i) {
            auto t = torch::full({batch}, grid[i], torch::kLong);
            auto x = torch::randn_like(in.x_t);
            auto uncached = model(x, t, in.cond);
            auto cached = model->forward_cached(x, i, cache);
            INFO("step " << grid[i]);
            CHECK(torch::allclose(cached, uncached, /*rtol=*/1e-6, /*atol=*/1e-6));
        }
    }
}

TEST_CASE(
    "denoiser: decoding distinct inputs through rows equals decoding the repeated inputs, "
    "values and gradients",
    "[model]") {
    torch::manual_seed(3);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    sb::model::freeze(*model);
    // Two windows, each decoded under its condition and under the null condition (the
    // guided pair), plus a third row reusing window 0 (any gather is allowed).
    auto in = random_inputs(config, 2, 40);
    const at::Tensor rows = torch::tensor({0, 1, 0, 1, 0}, torch::kLong);
    const at::Tensor keep = torch::tensor({true, true, false, false, true});
    sb::model::DenoiserCache cache;
    {
        torch::NoGradGuard no_grad;
        cache = model->prepare(in.cond.index_select(0, rows), {700, 20}, keep);
    }
    for (size_t step : {size_t{0}, size_t{1}}) {
        INFO("step " << step);
        const at::Tensor distinct = in.x_t.clone().requires_grad_(true);
        const at::Tensor repeated = in.x_t.index_select(0, rows).detach().requires_grad_(true);
        const at::Tensor shared = model->forward_cached(distinct, step, cache, rows);
        const at::Tensor reference = model->forward_cached(repeated, step, cache);
        REQUIRE(shared.sizes() == reference.sizes());
        const double scale = reference.abs().max().item<double>();
        CHECK((shared - reference).abs().max().item<double>() <= 1e-5 * scale);
        // The gradient through a shared input is the sum over the rows that took it.
        const at::Tensor cotangent = torch::randn_like(reference);
        const at::Tensor shared_grad = torch::autograd::grad({shared}, {distinct}, {cotangent})[0];
        const at::Tensor repeated_grad =
            torch::autograd::grad({reference}, {repeated}, {cotangent})[0];
        const at::Tensor summed = torch::zeros_like(in.x_t).index_add_(0, rows, repeated_grad);
        const double grad_scale = summed.abs().max().item<double>();
        REQUIRE(grad_scale > 0);
        CHECK((shared_grad - summed).abs().max().item<double>() <= 1e-5 * grad_scale);
        // Without gradients (inference mode inside) the same values.
        torch::NoGradGuard no_grad;
        CHECK(torch::allclose(model->forward_cached(in.x_t, step, cache, rows), shared.detach(),
                              1e-6, 1e-6));
    }
}

TEST_CASE("denoiser: with the condition dropped the output does not depend on it", "[model]") {
    torch::manual_seed(2);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    torch::NoGradGuard no_grad;
    auto in = random_inputs(config, 2, 50);
    auto other_cond = torch::randn_like(in.cond) * 3.0;
    auto drop = torch::zeros({2}, torch::kBool);
    auto keep = torch::ones({2}, torch::kBool);
    CHECK(torch::equal(model(in.x_t, in.t, in.cond, drop), model(in.x_t, in.t, other_cond, drop)));
    // ...while a kept condition matters.
    CHECK_FALSE(
        torch::allclose(model(in.x_t, in.t, in.cond, keep), model(in.x_t, in.t, other_cond, keep)));
    CHECK(torch::equal(model(in.x_t, in.t, in.cond, keep), model(in.x_t, in.t, in.cond)));
}

TEST_CASE("denoiser: rotary attention scores depend only on position differences", "[model]") {
    const int64_t width = 16, frames = 12;
    sb::model::RotaryEmbedding rotary(width, frames);
    torch::manual_seed(4);
    // The same query and key vector at every position.
    auto q = torch::randn({1, 1, width}).expand({1, frames, width}).contiguous();
    auto k = torch::randn({1, 1, width}).expand({1, frames, width}).contiguous();
    auto scores = torch::matmul(rotary.rotate(q, 0), rotary.rotate(k, 0).transpose(1, 2))[0];
    for (int64_t m = 0; m < frames; ++m) {
        for (int64_t n = 0; n < frames; ++n) {
            INFO("m " << m << " n " << n);
            int64_t m0 = std::max<int64_t>(m - n, 0), n0 = m0 - (m - n);
            CHECK(scores[m][n].item<float>() == Approx(scores[m0][n0].item<float>()).margin(1e-5));
        }
    }
    // Positions do matter (the embedding is not the identity) and norms are preserved.
    CHECK(std::abs(scores[0][0].item<float>() - scores[0][3].item<float>()) > 1e-3);
    CHECK(torch::allclose(rotary.rotate(q, 0).norm(2, -1), q.norm(2, -1), 1e-5, 1e-5));
    // An offset shifts positions.
    CHECK(torch::allclose(rotary.rotate(q.slice(1, 0, 4), 5), rotary.rotate(q, 0).slice(1, 5, 9)));
}

TEST_CASE("rotary: queries and keys rotated in one pass equal two rotations bit for bit",
          "[model]") {
    const int64_t width = 8, frames = 6;
    const double scale = 1.0 / std::sqrt(4.0);
    sb::model::RotaryEmbedding rotary(width, frames + 2, /*base=*/10000.0, scale);
    torch::manual_seed(5);
    // q, k and v of one projection: [B, T, 3, W]; queries and keys are a strided view of it.
    auto projected = torch::randn({2, frames, 3, width});
    auto q = projected.select(2, 0), k = projected.select(2, 1);
    auto both = rotary.rotate_queries_keys(projected.narrow(2, 0, 2), scale);
    REQUIRE(both.sizes() == torch::IntArrayRef({2, frames, 2, width}));
    CHECK(torch::equal(both.select(2, 0), rotary.rotate(q, 0, scale)));
    CHECK(torch::equal(both.select(2, 1), rotary.rotate(k, 0)));
    // The precomputed query tables equal scaling per call (a rotary without them).
    sb::model::RotaryEmbedding plain(width, frames + 2);
    CHECK(torch::equal(rotary.rotate(q, 0, scale), plain.rotate(q, 0, scale)));
    CHECK(torch::equal(both.select(2, 1), plain.rotate(k, 0)));
    // Another scale or dtype takes the general path and still agrees.
    CHECK(torch::equal(rotary.rotate_queries_keys(projected.narrow(2, 0, 2), 0.3).select(2, 0),
                       plain.rotate(q, 0, 0.3)));
    auto as_double = projected.to(torch::kDouble);
    CHECK(torch::allclose(
        rotary.rotate_queries_keys(as_double.narrow(2, 0, 2), scale).select(2, 0).to(torch::kFloat),
        both.select(2, 0), 1e-6, 1e-6));
}

TEST_CASE("denoiser: the cached forward without gradients returns an ordinary tensor", "[model]") {
    // It runs in inference mode; callers may still update the result in place or take
    // gradients through it later.
    torch::manual_seed(6);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    auto in = random_inputs(config, 1, config.frames);
    at::Tensor out;
    {
        torch::NoGradGuard no_grad;
        auto cache = model->prepare(in.cond, {10, 500});
        out = model->forward_cached(in.x_t, 1, cache);
    }
    CHECK_FALSE(out.is_inference());
    out.mul_(2.0);
    CHECK(out.requires_grad_(true).requires_grad());
}

TEST_CASE("denoiser: frozen parameters still give gradients with respect to the motion",
          "[model]") {
    torch::manual_seed(5);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    sb::model::freeze(*model);
    for (const auto& p : model->parameters()) REQUIRE_FALSE(p.requires_grad());
    auto in = random_inputs(config, 1, 30);
    std::vector<int64_t> grid = {600};
    sb::model::DenoiserCache cache;
    {
        torch::NoGradGuard no_grad;
        cache = model->prepare(in.cond, grid);
    }
    auto x = in.x_t.clone().requires_grad_(true);
    auto loss = model->forward_cached(x, 0, cache).square().sum();
    auto grad = torch::autograd::grad({loss}, {x})[0];
    CHECK(grad.sizes() == x.sizes());
    CHECK(grad.abs().sum().item<float>() > 0);
}

TEST_CASE("denoiser: a model converted to double computes in double", "[model]") {
    torch::manual_seed(6);
    auto config = tiny_config();
    sb::model::Denoiser model(config);
    model->eval();
    auto in = random_inputs(config, 1, 20);
    auto single = model(in.x_t, in.t, in.cond);
    model->to(torch::kDouble);
    auto x = in.x_t.to(torch::kDouble).requires_grad_(true);
    auto out = model(x, in.t, in.cond.to(torch::kDouble));
    CHECK(out.scalar_type() == torch::kDouble);
    CHECK(torch::allclose(out.to(torch::kFloat), single, 1e-4, 1e-4));
    auto grad = torch::autograd::grad({out.sum()}, {x})[0];
    CHECK(grad.scalar_type() == torch::kDouble);
}
