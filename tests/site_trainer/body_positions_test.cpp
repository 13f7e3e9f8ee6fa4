#include "site_trainer/body_positions.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <cmath>

#include "common/motion/features.h"
#include "common/motion/rotation.h"
#include "site_trainer/train_command.h"
#include "site_trainer/trainer.h"
#include "tests/common/motion/procedural.h"

using namespace sb;

namespace {

struct EncodedWalk {
    motion::FeatureLayout layout;
    motion::EncodedMotion encoded;
    motion::Motion decoded;  // what the features say, on the layout's skeleton
};

EncodedWalk encoded_walk() {
    const motion::Motion walk = test::procedural_walk({.frames = 40});
    EncodedWalk w;
    w.layout = motion::make_layout(walk.skeleton).value();
    w.encoded = motion::encode_motion(w.layout, walk).value();
    w.decoded = motion::decode_motion(w.layout, w.encoded).value();
    return w;
}

// Some statistics that are not the identity, so the de-standardization is tested too.
motion::Standardization some_statistics(int features) {
    motion::Standardization s;
    for (int f = 0; f < features; ++f) {
        s.feature_mean.push_back(0.1f * static_cast<float>(f % 7) - 0.3f);
        s.feature_std.push_back(0.5f + 0.05f * static_cast<float>(f % 5));
    }
    s.condition_mean = {0, 0, 0};
    s.condition_std = {1, 1, 1};
    return s;
}

}  // namespace

TEST_CASE(
    "body positions: the features' forward kinematics is the motion's, heading and path "
    "removed",
    "[site]") {
    const EncodedWalk w = encoded_walk();
    const int frames = w.encoded.frames;
    const int f = w.layout.feature_dim();
    const motion::Standardization stats = some_statistics(f);
    std::vector<float> standardized = w.encoded.features;
    stats.standardize_features(standardized);
    const auto body = site::BodyPositions::make(w.layout, stats).value();
    const at::Tensor out = body(torch::tensor(standardized).view({1, frames, f}));
    REQUIRE(out.sizes() == at::IntArrayRef({1, frames, w.layout.joints(), 3}));

    const std::vector<motion::Vec3> world = motion::forward_kinematics(w.decoded);
    const auto joints = static_cast<size_t>(w.layout.joints());
    double worst = 0;
    for (int t = 0; t < frames; ++t) {
        const motion::Quat unturn = motion::conjugate(
            motion::quat_from_heading(motion::split_heading(w.decoded.rotation(t, 0)).heading));
        const motion::Vec3 root = world[static_cast<size_t>(t) * joints];
        for (size_t j = 0; j < joints; ++j) {
            motion::Vec3 p = world[static_cast<size_t>(t) * joints + j];
            p = motion::rotate(unturn, {p.x - root.x, p.y, p.z - root.z});
            const at::Tensor got = out[0][t][static_cast<int64_t>(j)];
            worst = std::max({worst, std::fabs(got[0].item<double>() - p.x),
                              std::fabs(got[1].item<double>() - p.y),
                              std::fabs(got[2].item<double>() - p.z)});
        }
    }
    CHECK(worst < 1e-4);  // metres, float32 through 20 joints
}

TEST_CASE(
    "body positions: gradients reach the features, and a layout without rotations is "
    "refused by name",
    "[site]") {
    const EncodedWalk w = encoded_walk();
    const int f = w.layout.feature_dim();
    const motion::Standardization stats = some_statistics(f);
    const auto body = site::BodyPositions::make(w.layout, stats).value();
    at::Tensor x = torch::randn({2, 5, f}).requires_grad_(true);
    body(x).pow(2).sum().backward();
    REQUIRE(x.grad().defined());
    // The root's tilt and a rotation move joints; the contact flags move nothing.
    const motion::ChannelRange* contact = w.layout.find_range("foot_contact");
    REQUIRE(contact != nullptr);
    CHECK(x.grad().narrow(2, 1, 6).abs().sum().item<double>() > 0);
    CHECK(x.grad()
              .narrow(2, contact->begin, contact->end - contact->begin)
              .abs()
              .sum()
              .item<double>() == 0);

    motion::FeatureLayout broken = w.layout;
    for (auto& r : broken.features) {
        if (r.name == "joint_rotation_6d") r.name = "something_else";
    }
    const auto refused = site::BodyPositions::make(broken, stats);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("joint_rotation_6d"));
    motion::Standardization short_stats = stats;
    short_stats.feature_mean.pop_back();
    const auto mismatched = site::BodyPositions::make(w.layout, short_stats);
    REQUIRE_FALSE(mismatched.ok());
    CHECK_THAT(mismatched.status().message(), Catch::Contains("standardization"));
}

TEST_CASE("trainer: the position loss needs the forward kinematics and is not offered with DP",
          "[site]") {
    site::TrainerOptions options;
    options.position_weight = 1;
    CHECK(options.validate().ok());
    options.dp.enabled = true;
    options.dp.noise_multiplier = 1;
    const Status refused = options.validate();
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.message(), Catch::Contains("DP-SGD"));
    options.position_weight = -1;
    options.dp = {};
    CHECK_FALSE(options.validate().ok());

    // train turns it on by default and refuses it beside a DP option, naming the flag.
    site::TrainOptions train;
    train.style = "walk";
    CHECK(train.trainer.position_weight == 1.0);
    CHECK(train.validate().ok());
    train.dp_requested = true;
    train.dp_epsilon = 8;
    const Status with_dp = train.validate();
    REQUIRE_FALSE(with_dp.ok());
    CHECK_THAT(with_dp.message(), Catch::Contains("--position-weight"));
    train.trainer.position_weight = 0;
    CHECK(train.validate().ok());
}
