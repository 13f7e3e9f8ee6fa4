#pragma once

#include <torch/torch.h>

#include "common/model/manifest.h"
#include "common/motion/features.h"

// Small real objects for model tests: a 7-joint legged skeleton's layout and a manifest for it.
namespace sb::test {

inline motion::Skeleton legged_skeleton() {
    using motion::Channel;
    const std::vector<Channel> rot = {Channel::kZrotation, Channel::kXrotation,
                                      Channel::kYrotation};
    motion::Skeleton s;
    auto add = [&](std::string name, int parent, motion::Vec3 offset) {
        motion::Joint j;
        j.name = std::move(name);
        j.parent = parent;
        j.offset = offset;
        j.channels = rot;
        s.joints.push_back(j);
    };
    add("Hips", -1, {0, 0.9, 0});
    s.joints[0].channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                            Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
    add("LeftUpLeg", 0, {0.1, -0.05, 0});
    add("LeftFoot", 1, {0, -0.8, 0});
    add("LeftToe", 2, {0, -0.05, 0.12});
    add("RightUpLeg", 0, {-0.1, -0.05, 0});
    add("RightFoot", 4, {0, -0.8, 0});
    add("RightToe", 5, {0, -0.05, 0.12});
    s.joints[3].end_site = motion::Vec3{0, 0, 0.05};
    s.joints[6].end_site = motion::Vec3{0, 0, 0.05};
    return s;
}

inline motion::FeatureLayout legged_layout() {
    auto layout = motion::make_layout(legged_skeleton());
    if (!layout.ok()) throw std::runtime_error(layout.status().message());
    return *layout;
}

// A complete, valid manifest for `preset` on the legged layout (weights digest of zeros).
inline model::Manifest legged_manifest(const std::string& preset = "tiny") {
    model::Manifest m;
    m.style = "stomp";
    m.layout = legged_layout();
    auto config = model::preset_config(preset, m.layout.feature_dim(), m.layout.condition_dim());
    if (!config.ok()) throw std::runtime_error(config.status().message());
    m.architecture = *config;
    const auto f = static_cast<size_t>(m.layout.feature_dim());
    const auto c = static_cast<size_t>(m.layout.condition_dim());
    for (size_t i = 0; i < f; ++i) {
        m.standardization.feature_mean.push_back(0.1f * static_cast<float>(i));
        m.standardization.feature_std.push_back(0.5f + 0.01f * static_cast<float>(i));
    }
    m.standardization.condition_mean.assign(c, 0.2f);
    m.standardization.condition_std.assign(c, 1.5f);
    m.training = {preset, 300, 16, 7, 40, 1.25, 0.125};
    m.weights_sha256 = std::string(64, '0');
    return m;
}

}  // namespace sb::test
