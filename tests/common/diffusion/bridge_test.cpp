#include "common/diffusion/bridge.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <cmath>

#include "common/diffusion/schedule.h"
#include "common/diffusion/transfer.h"
#include "common/model/model_dir.h"
#include "tests/common/diffusion/bridge_fixture.h"

using namespace sb;
using namespace sb::diffusion;

namespace {

DdimGrid grid_of(int steps) {
    const CosineSchedule schedule;
    return make_ddim_grid(schedule.alpha_bars(), steps).value();
}

at::Tensor raw_condition(const test::TinyStyle& style, const motion::Motion& m) {
    auto encoded = motion::encode_motion(style.layout, m).value();
    return torch::tensor(encoded.condition).view({1, m.frames(), style.layout.condition_dim()});
}

}  // namespace

TEST_CASE("bridge: the cached, windowed denoiser equals the model's uncached forward",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto style = test::make_tiny_style(skeleton, 1);
    const DdimGrid grid = grid_of(10);
    const int64_t f = style.layout.feature_dim();
    model::Denoiser denoiser = style.denoiser;
    torch::NoGradGuard no_grad;
    for (int frames : {60, 45, 150}) {
        INFO("frames " << frames);
        const auto walk = test::procedural_walk(skeleton, frames, 30.0);
        const at::Tensor cond_raw = raw_condition(style, walk);
        const at::Tensor cond = Standardizer(style.standardization).condition_to_model(cond_raw);
        const WindowPlan plan = plan_windows(frames, 60, 20);
        CachedModelDenoiser cached(style.denoiser, split_windows(cond, plan), grid);
        WindowedDenoiser windowed(cached, plan);
        const at::Tensor x = torch::randn({1, frames, f});
        for (int64_t t : {grid.timesteps.front(), grid.timesteps[4], grid.timesteps.back()}) {
            // Reference: the plain forward on every window, blended.
            std::vector<at::Tensor> outputs;
            for (int64_t s : plan.starts) {
                outputs.push_back(denoiser->forward(x.narrow(1, s, plan.window),
                                                    torch::full({1}, t, torch::kLong),
                                                    cond.narrow(1, s, plan.window)));
            }
            const at::Tensor expected = blend_windows(torch::cat(outputs, 0), plan);
            CHECK(torch::allclose(windowed.predict_x0(x, t), expected, /*rtol=*/1e-5,
                                  /*atol=*/1e-5));
        }
        CHECK_THROWS(cached.predict_x0(split_windows(x, plan), 500));  // not on the grid
    }
}

TEST_CASE(
    "bridge: the KMCG gradient through the tiny denoiser matches finite differences in "
    "double",
    "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    auto style = test::make_tiny_style(skeleton, 2);
    style.denoiser->to(torch::kDouble);
    const DdimGrid grid = grid_of(10);
    const int frames = 60;
    const auto walk = test::procedural_walk(skeleton, frames, 30.0);
    const at::Tensor cond = Standardizer(style.standardization)
                                .condition_to_model(raw_condition(style, walk))
                                .to(torch::kDouble);
    CachedModelDenoiser cached(style.denoiser, cond, grid);
    const int64_t f = style.layout.feature_dim();
    torch::manual_seed(4);
    const at::Tensor features = torch::randn({1, frames, f}, torch::kDouble);
    Standardizer identity(style.standardization);
    identity.feature_mean = torch::zeros({f}, torch::kDouble);
    identity.feature_std = torch::ones({f}, torch::kDouble);
    const KeyframeMeasurement m =
        keyframe_measurement(identity, style.layout, features, {{10, 30, 50}});
    const at::Tensor x = torch::randn({1, frames, f}, torch::kDouble);
    const int64_t t = grid.timesteps[5];
    const ConstraintGradient g = constraint_gradient(cached, x, t, m);
    auto norm_at = [&](const at::Tensor& at_x) {
        torch::NoGradGuard no_grad;
        return ((m.values - cached.predict_x0(at_x, t)) * m.mask).norm().item<double>();
    };
    CHECK(g.residual_norm.item<double>() == Approx(norm_at(x)).epsilon(1e-12));
    for (int trial = 0; trial < 3; ++trial) {
        const at::Tensor v = torch::randn_like(x);
        const double h = 1e-6;
        const double numeric = (norm_at(x + v * h) - norm_at(x - v * h)) / (2.0 * h);
        const double analytic = (g.gradient * v).sum().item<double>();
        CHECK(analytic == Approx(numeric).epsilon(1e-6));
    }
    // The mask never covers contact channels.
    const auto contact = style.layout.contact_mask();
    for (int64_t c = 0; c < f; ++c) {
        CHECK(m.mask[0][10][c].item<double>() == (contact[static_cast<size_t>(c)] ? 0.0 : 1.0));
    }
}

TEST_CASE("transfer: output is on the input's skeleton, at 30 fps, as long, on the same path",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 3);
    const auto target = test::make_tiny_style(skeleton, 4);
    TransferOptions options;
    options.steps = 6;
    // 60 fps input, long enough for windows (tiny models have 60-frame clips).
    const auto input = test::procedural_walk(skeleton, 301, 60.0);
    const auto resampled = motion::resample(input, 30.0).value();
    for (auto method : {TransferMethod::kVanilla, TransferMethod::kKmcg}) {
        options.method = method;
        INFO("method " << transfer_method_name(method));
        const auto out = transfer_motion(source.view("a"), target.view("b"), input, options);
        REQUIRE(out.ok());
        CHECK(out->fps == 30.0);
        CHECK(out->frames() == resampled.frames());
        CHECK(out->skeleton == input.skeleton);
        CHECK(out->validate().ok());
        double worst = 0.0;
        for (int t = 0; t < out->frames(); ++t) {
            const auto& a = out->root_position[static_cast<size_t>(t)];
            const auto& b = resampled.root_position[static_cast<size_t>(t)];
            worst = std::max(worst, std::hypot(a.x - b.x, a.z - b.z));
        }
        CHECK(worst < 0.01);  // metres: the root path is the source's condition
    }
}

TEST_CASE("transfer: KMCG output keeps the source's keyframe poses", "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 5);
    const auto target = test::make_tiny_style(skeleton, 6);
    const auto input = test::procedural_walk(skeleton, 150, 30.0);
    TransferOptions options;
    options.steps = 5;
    options.keyframe_restyle = 0.0;  // the paper's KMCG: the source's poses exactly
    const auto out = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const auto keys = motion_keyframes(input, options.keyframes, options.min_gap);
    REQUIRE(keys.size() == 5);
    const auto before = motion::encode_motion(source.layout, input).value();
    const auto after = motion::encode_motion(source.layout, out).value();
    const auto contact = source.layout.contact_mask();
    const int64_t f = source.layout.feature_dim();
    double worst_key = 0.0;
    double typical_other = 0.0;
    for (int t = 0; t < input.frames(); ++t) {
        const bool is_key = std::find(keys.begin(), keys.end(), t) != keys.end();
        for (int64_t c = 0; c < f; ++c) {
            if (contact[static_cast<size_t>(c)]) continue;
            const size_t i = static_cast<size_t>(t * f + c);
            const double d = std::abs(before.features[i] - after.features[i]);
            if (is_key)
                worst_key = std::max(worst_key, d);
            else
                typical_other += d;
        }
    }
    typical_other /= static_cast<double>((input.frames() - 5) * f);
    INFO("keyframes differ by at most " << worst_key << ", other frames by " << typical_other);
    CHECK(worst_key < 1e-3);      // decode + encode rounding only
    CHECK(typical_other > 0.01);  // the rest was generated by the (untrained) target model
}

TEST_CASE("bridge: a keyframe restyle mixes the target's and the source's standardization",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto style = test::make_tiny_style(skeleton, 2);
    const int64_t f = style.layout.feature_dim();
    const Standardizer source(style.standardization);
    Standardizer target(style.standardization);
    target.feature_mean = target.feature_mean + 0.3;
    target.feature_std = target.feature_std * 2.0;
    torch::manual_seed(5);
    const at::Tensor raw = torch::randn({2, 30, f});
    const std::vector<std::vector<int>> keys = {{3, 20}, {10}};
    const at::Tensor in_target = target.features_to_model(raw);
    const at::Tensor in_source = source.features_to_model(raw);
    const auto paper = keyframe_measurement(target, style.layout, raw, keys);
    CHECK(torch::equal(paper.values, in_target));
    CHECK(torch::equal(keyframe_measurement(target, style.layout, raw, keys, &source, 0.0).values,
                       in_target));
    const auto full = keyframe_measurement(target, style.layout, raw, keys, &source, 1.0);
    CHECK(torch::allclose(full.values, in_source, 1e-6, 1e-6));
    const auto half = keyframe_measurement(target, style.layout, raw, keys, &source, 0.5);
    CHECK(torch::allclose(half.values, (in_target + in_source) * 0.5, 1e-6, 1e-6));
    CHECK(torch::equal(half.mask, paper.mask));  // the same entries are measured
    // A pose at the source style's mean becomes the target style's mean under the full restyle.
    const at::Tensor at_mean = source.feature_mean.view({1, 1, f}).expand({2, 30, f});
    const auto mean_pose = keyframe_measurement(target, style.layout, at_mean, keys, &source, 1.0);
    CHECK(target.features_to_raw(mean_pose.values)
              .sub(target.feature_mean)
              .abs()
              .max()
              .item<double>() < 1e-5);
    CHECK_THROWS(keyframe_measurement(target, style.layout, raw, keys, &source, 1.5));
    CHECK_THROWS(keyframe_measurement(target, style.layout, raw, keys, nullptr, 0.5));
}

TEST_CASE(
    "transfer: a restyled KMCG keyframe sits at the source's offset in the target's "
    "statistics",
    "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 5);
    auto target = test::make_tiny_style(skeleton, 6);
    // A target style that stands 10 cm lower with twice the spread of root heights.
    target.standardization.feature_mean[0] -= 0.1f;
    target.standardization.feature_std[0] *= 2.0f;
    const auto input = test::procedural_walk(skeleton, 150, 30.0);
    const auto before = motion::encode_motion(source.layout, input).value();
    const int64_t f = source.layout.feature_dim();
    const double mu_s = source.standardization.feature_mean[0];
    const double sd_s = source.standardization.feature_std[0];
    const double mu_t = target.standardization.feature_mean[0];
    const double sd_t = target.standardization.feature_std[0];
    for (double restyle : {0.0, 0.5, 1.0}) {
        TransferOptions options;
        options.steps = 5;
        options.keyframe_restyle = restyle;
        const auto out =
            transfer_motion(source.view("a"), target.view("b"), input, options).value();
        const auto after = motion::encode_motion(source.layout, out).value();
        const auto keys = motion_keyframes(input, options.keyframes, options.min_gap);
        REQUIRE(keys.size() == 5);
        for (int t : keys) {
            const double raw = before.features[static_cast<size_t>(t * f)];  // root height
            const double restyled = mu_t + sd_t * (raw - mu_s) / sd_s;
            const double expected = (1.0 - restyle) * raw + restyle * restyled;
            INFO("restyle " << restyle << ", keyframe " << t << ": source height " << raw);
            CHECK(after.features[static_cast<size_t>(t * f)] == Approx(expected).margin(1e-3));
        }
    }
    TransferOptions bad;
    bad.keyframe_restyle = 1.5;
    CHECK_FALSE(bad.validate().ok());
    bad.keyframe_restyle = std::nan("");
    CHECK_FALSE(bad.validate().ok());
    bad = TransferOptions{};
    for (double content : {-0.1, 1.5, std::nan("")}) {
        bad.content = content;
        CHECK_FALSE(bad.validate().ok());
    }
}

TEST_CASE("transfer: the same seed gives the same motion", "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 7);
    const auto target = test::make_tiny_style(skeleton, 8);
    const auto input = test::procedural_walk(skeleton, 80, 30.0);
    TransferOptions options;
    options.steps = 4;
    options.seed = 9;
    const auto a = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const auto b = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const bool same = a.local_rotation == b.local_rotation && a.root_position == b.root_position;
    CHECK(same);
}

TEST_CASE("transfer: refuses models that cannot be bridged and motions it cannot take",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 10);
    auto renamed = skeleton;
    renamed.joints[2].name = "LeftKnee";
    const auto other = test::make_tiny_style(renamed, 11);
    const auto input = test::procedural_walk(skeleton, 60, 30.0);
    TransferOptions options;
    options.steps = 2;

    auto mismatch = transfer_motion(source.view("happy"), other.view("sad"), input, options);
    REQUIRE_FALSE(mismatch.ok());
    INFO(mismatch.status().message());
    CHECK(mismatch.status().code() == StatusCode::kInvalidArgument);
    CHECK(mismatch.status().message().find("LeftKnee") != std::string::npos);
    CHECK(mismatch.status().message().find("'happy'") != std::string::npos);

    auto wrong_skeleton = transfer_motion(source.view("a"), source.view("a"),
                                          test::procedural_walk(renamed, 60, 30.0), options);
    REQUIRE_FALSE(wrong_skeleton.ok());
    CHECK(wrong_skeleton.status().message().find("LeftKnee") != std::string::npos);

    auto short_motion = transfer_motion(source.view("a"), source.view("a"),
                                        test::procedural_walk(skeleton, 5, 30.0), options);
    REQUIRE_FALSE(short_motion.ok());
    CHECK(short_motion.status().message().find("at least 8") != std::string::npos);

    options.steps = 0;
    CHECK_FALSE(transfer_motion(source.view("a"), source.view("a"), input, options).ok());
    CHECK_FALSE(parse_transfer_method("ddpm").ok());
    CHECK(parse_transfer_method("projection").value() == TransferMethod::kProjection);
}

TEST_CASE("transfer: motions shorter than a clip run at their own length", "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 12);
    const auto input = test::procedural_walk(skeleton, 25, 30.0);
    TransferOptions options;
    options.steps = 3;
    const auto out = transfer_motion(source.view("a"), source.view("a"), input, options);
    REQUIRE(out.ok());
    CHECK(out->frames() == 25);
}

TEST_CASE("bridge: path guidance combines the conditioned and the null-condition predictions",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto style = test::make_tiny_style(skeleton, 3);
    const DdimGrid grid = grid_of(10);
    const int64_t f = style.layout.feature_dim();
    model::Denoiser denoiser = style.denoiser;
    torch::NoGradGuard no_grad;
    const auto walk = test::procedural_walk(skeleton, 60, 30.0);
    const at::Tensor cond =
        Standardizer(style.standardization).condition_to_model(raw_condition(style, walk));
    const at::Tensor two_cond = torch::cat({cond, cond});
    const at::Tensor x = torch::randn({2, 60, f});
    CachedModelDenoiser plain(style.denoiser, two_cond, grid);
    CachedModelDenoiser unguided(style.denoiser, two_cond, grid, 1.0);
    for (int64_t t : {grid.timesteps.front(), grid.timesteps.back()}) {
        const at::Tensor time = torch::full({2}, t, torch::kLong);
        const at::Tensor with_path = denoiser->forward(x, time, two_cond);
        const at::Tensor without =
            denoiser->forward(x, time, two_cond, torch::zeros({2}, torch::kBool));
        // The learned null condition is not the path: guidance has something to weigh.
        REQUIRE((with_path - without).abs().max().item<double>() > 1e-3);
        CHECK(torch::equal(unguided.predict_x0(x, t), plain.predict_x0(x, t)));
        for (double g : {0.0, 0.75, 2.0}) {
            INFO("guidance " << g << ", t " << t);
            CachedModelDenoiser guided(style.denoiser, two_cond, grid, g);
            const at::Tensor expected = without + g * (with_path - without);
            CHECK(torch::allclose(guided.predict_x0(x, t), expected, 1e-5, 1e-5));
        }
    }
    CHECK_THROWS(CachedModelDenoiser(style.denoiser, two_cond, grid, -0.5));
    // The default is a tuned setting (docs/transfer.md), not a rule: only its validity is.
    TransferOptions options;
    CHECK(options.validate().ok());
    options.path_guidance = 4.5;
    CHECK_FALSE(options.validate().ok());
    options.path_guidance = -0.1;
    CHECK_FALSE(options.validate().ok());
    options.path_guidance = 0.0;
    CHECK(options.validate().ok());
}

TEST_CASE("transfer: the KMCG step is alpha at 50 DDIM steps and shrinks with finer grids",
          "[diffusion]") {
    TransferOptions options;
    options.alpha = 0.2;
    options.steps = 50;
    CHECK(kmcg_options(TransferMethod::kKmcg, options).alpha == Approx(0.2));
    options.steps = 100;
    CHECK(kmcg_options(TransferMethod::kKmcg, options).alpha == Approx(0.1));
    options.steps = 10;
    CHECK(kmcg_options(TransferMethod::kKmcg, options).alpha == Approx(1.0));
    // The switches follow the method, not options.method.
    CHECK_FALSE(kmcg_options(TransferMethod::kProjection, options).gradient);
    CHECK(kmcg_options(TransferMethod::kProjection, options).project);
    CHECK_FALSE(kmcg_options(TransferMethod::kVanilla, options).project);
}

TEST_CASE("transfer: the inversion stops at invert_time and the decoding starts there",
          "[diffusion]") {
    const CosineSchedule schedule;
    const DdimGrid full = make_ddim_grid(schedule.alpha_bars(), 5).value();  // 199, 399, ... 999
    TransferOptions options;
    options.invert_time = 999;
    CHECK(transfer_grid(full, options).timesteps == full.timesteps);
    options.invert_time = 598;  // between levels: the level below
    const DdimGrid part = transfer_grid(full, options);
    CHECK(part.timesteps == std::vector<int64_t>{199, 399});
    CHECK(part.alpha_bar ==
          std::vector<double>(full.alpha_bar.begin(), full.alpha_bar.begin() + 3));
    options.invert_time = 100;  // below the first level: one step still runs
    CHECK(transfer_grid(full, options).steps() == 1);
    CHECK_THROWS(truncated_grid(full, 0));
    CHECK_THROWS(truncated_grid(full, 6));

    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 7);
    const auto target = test::make_tiny_style(skeleton, 8);
    const auto input = test::procedural_walk(skeleton, 80, 30.0);
    options.method = TransferMethod::kKmcg;
    options.steps = 5;
    options.renoise_time = 0;
    auto run = [&](int64_t invert_time, std::vector<std::pair<std::string, int>>* seen) {
        options.invert_time = invert_time;
        TransferProgress progress = [&](std::string_view phase, int done, int total) {
            if (seen) seen->emplace_back(std::string(phase) + " " + std::to_string(done), total);
        };
        return transfer_motion(source.view("a"), target.view("b"), input, options, progress)
            .value();
    };
    std::vector<std::pair<std::string, int>> seen;
    const auto partial = run(599, &seen);
    // Three levels each way: inversion 0 -> 3, decoding 3 -> 0, each reported of 3.
    REQUIRE_FALSE(seen.empty());
    for (const auto& [step, total] : seen) CHECK(total == 3);
    CHECK(seen.front().first == "invert 0");
    CHECK(seen.back().first == "decode 3");
    const auto whole = run(999, nullptr);
    const bool partial_differs = partial.local_rotation != whole.local_rotation;
    CHECK(partial_differs);
    const bool same_again = run(599, nullptr).local_rotation == partial.local_rotation;
    CHECK(same_again);
    options.invert_time = 0;
    CHECK_FALSE(options.validate().ok());
    options.invert_time = 1000;
    CHECK_FALSE(options.validate().ok());
}

TEST_CASE("transfer: renoising before the inversion is seeded, bounded, and off at 0",
          "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source = test::make_tiny_style(skeleton, 7);
    const auto target = test::make_tiny_style(skeleton, 8);
    const auto input = test::procedural_walk(skeleton, 80, 30.0);
    TransferOptions options;
    options.method = TransferMethod::kVanilla;
    options.steps = 5;  // times 199, 399, ...
    options.renoise_time = 0;
    const auto plain = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    options.renoise_time = 150;  // below the first grid time: nothing to renoise
    const auto below = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const bool below_is_plain = below.local_rotation == plain.local_rotation;
    CHECK(below_is_plain);
    options.renoise_time = 450;
    options.seed = 1;
    const auto a = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const auto again = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const bool same_seed_same = a.local_rotation == again.local_rotation;
    const bool renoised_differs = a.local_rotation != plain.local_rotation;
    CHECK(same_seed_same);
    CHECK(renoised_differs);
    options.seed = 2;
    const auto other = transfer_motion(source.view("a"), target.view("b"), input, options).value();
    const bool seeds_differ = other.local_rotation != a.local_rotation;
    CHECK(seeds_differ);
    options.renoise_time = 1000;
    CHECK_FALSE(options.validate().ok());
    options.renoise_time = -1;
    CHECK_FALSE(options.validate().ok());
}

namespace {

// Two styles of one untrained style-conditioned base: one network, two bound styles, one
// standardization (as two adapters of one base are).
struct SharedBase {
    test::TinyStyle a, b;
};

SharedBase shared_base(uint64_t seed) {
    SharedBase shared;
    shared.a = test::make_tiny_style(test::test_skeleton(), seed);
    model::DenoiserConfig config = shared.a.denoiser->config();
    config.styles = 2;
    torch::manual_seed(seed);
    model::Denoiser base(config);
    base->eval();
    model::freeze(*base);
    {
        torch::NoGradGuard no_grad;
        base->style_embeddings.normal_(0.0, 1.0);  // two clearly different styles
    }
    auto first = model::make_frozen_denoiser(config, model::parameter_tensors(*base));
    auto second = model::make_frozen_denoiser(config, model::parameter_tensors(*base));
    REQUIRE(first.ok());
    REQUIRE(second.ok());
    (*first)->set_style((*first)->table_style(1));
    (*second)->set_style((*second)->table_style(2));
    shared.b = shared.a;
    shared.a.denoiser = *first;
    shared.b.denoiser = *second;
    return shared;
}

}  // namespace

TEST_CASE("bridge: between styles of one base, KMCG's keyframes move by the models' mean postures",
          "[diffusion]") {
    const SharedBase shared = shared_base(21);
    const auto source = shared.a.view("brisk");
    const auto target = shared.b.view("stroll");
    auto walk = test::procedural_walk(test::test_skeleton(), 60, 30.0);
    auto encoded = motion::encode_motion(shared.a.layout, walk);
    REQUIRE(encoded.ok());
    const int64_t f = shared.a.layout.feature_dim(), c = shared.a.layout.condition_dim();
    const at::Tensor features = torch::tensor(encoded->features).view({1, 60, f});
    const at::Tensor condition = torch::tensor(encoded->condition).view({1, 60, c});
    const std::vector<std::vector<int>> keyframes = {{10, 40}};
    diffusion::TransferOptions options;
    options.keyframe_restyle = 1.0;
    const auto restyled =
        diffusion::transfer_measurement(source, target, features, condition, keyframes, options);
    // The offset: the target's mean motion less the source's (null condition), per channel.
    const at::Tensor offset = (diffusion::model_mean_motion(target, condition, /*on_path=*/false) -
                               diffusion::model_mean_motion(source, condition, /*on_path=*/false))
                                  .mean(1, true);
    CHECK(offset.abs().max().item<double>() > 1e-3);  // the styles differ
    const diffusion::Standardizer standardizer(shared.a.standardization);
    const auto expected = diffusion::keyframe_measurement(standardizer, shared.a.layout,
                                                          features + offset, keyframes);
    CHECK(torch::allclose(restyled.values, expected.values, 1e-5, 1e-5));
    CHECK(torch::equal(restyled.mask, expected.mask));
    // Half the restyle moves half the way; none keeps the source's poses exactly.
    options.keyframe_restyle = 0.5;
    const auto half =
        diffusion::transfer_measurement(source, target, features, condition, keyframes, options);
    const at::Tensor at_source = standardizer.features_to_model(features);
    CHECK(
        torch::allclose(half.values - at_source, 0.5 * (restyled.values - at_source), 1e-4, 1e-5));
    options.keyframe_restyle = 0.0;
    const auto none =
        diffusion::transfer_measurement(source, target, features, condition, keyframes, options);
    CHECK(torch::allclose(none.values, at_source, 1e-6, 1e-6));

    // A base itself (bound to no style) is no transfer's source or target.
    auto transferred = diffusion::transfer_motion(
        {"base", shared.a.denoiser, &shared.a.layout, &shared.a.standardization, true}, target,
        walk, options);
    REQUIRE_FALSE(transferred.ok());
    CHECK_THAT(transferred.status().message(), Catch::Contains("is a base model"));
}

TEST_CASE("bridge: models of their own keep the statistics' restyle", "[diffusion]") {
    const auto a = test::make_tiny_style(test::test_skeleton(), 5);
    auto b = test::make_tiny_style(test::test_skeleton(), 6);
    for (float& m : b.standardization.feature_mean) m += 0.2f;  // another style's statistics
    auto walk = test::procedural_walk(test::test_skeleton(), 60, 30.0);
    auto encoded = motion::encode_motion(a.layout, walk);
    REQUIRE(encoded.ok());
    const int64_t f = a.layout.feature_dim(), c = a.layout.condition_dim();
    const at::Tensor features = torch::tensor(encoded->features).view({1, 60, f});
    const at::Tensor condition = torch::tensor(encoded->condition).view({1, 60, c});
    diffusion::TransferOptions options;
    const auto measured = diffusion::transfer_measurement(a.view("a"), b.view("b"), features,
                                                          condition, {{20}}, options);
    const diffusion::Standardizer source_stats(a.standardization), target_stats(b.standardization);
    const auto expected = diffusion::keyframe_measurement(target_stats, a.layout, features, {{20}},
                                                          &source_stats, options.keyframe_restyle);
    CHECK(torch::equal(measured.values, expected.values));
}
