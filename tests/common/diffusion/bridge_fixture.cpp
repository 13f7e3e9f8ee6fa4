#include "tests/common/diffusion/bridge_fixture.h"

#include <torch/torch.h>

#include <cmath>
#include <stdexcept>

#include "common/motion/bvh.h"
#include "tests/test_support.h"

namespace sb::test {

motion::Skeleton test_skeleton() {
    auto read = motion::read_bvh(data_dir() / "bvh" / "valid" / "crlf_tabs_cm_zxy.bvh");
    if (!read.ok()) throw std::runtime_error(read.status().to_string());
    return read->skeleton;
}

motion::Motion procedural_walk(const motion::Skeleton& skeleton, int frames, double fps,
                               double speed, double turn, double phase) {
    motion::Motion m;
    m.skeleton = skeleton;
    m.fps = fps;
    const int joints = skeleton.size();
    double x = 0.0;
    double z = 0.0;
    for (int t = 0; t < frames; ++t) {
        const double time = t / fps;
        const double heading = turn * time;
        x += std::sin(heading) * speed / fps;
        z += std::cos(heading) * speed / fps;
        m.root_position.push_back({x, 0.9 + 0.02 * std::sin(4.0 * time + phase), z});
        for (int j = 0; j < joints; ++j) {
            motion::Quat q;
            if (j == 0) {
                q = motion::quat_from_heading(heading) *
                    motion::quat_from_axis_angle({1, 0, 0}, 0.05 * std::sin(4.0 * time));
            } else {
                const double a = 0.4 * std::sin(2.0 * time + 0.7 * j + phase);
                const double b = 0.15 * std::cos(3.0 * time + 1.3 * j);
                q = motion::quat_from_axis_angle({1, 0, 0}, a) *
                    motion::quat_from_axis_angle({0, 0, 1}, b);
            }
            m.local_rotation.push_back(q);
        }
    }
    motion::make_sign_continuous(m);
    return m;
}

TinyStyle make_tiny_style(const motion::Skeleton& skeleton, uint64_t seed, int64_t frames) {
    TinyStyle style;
    auto layout = motion::make_layout(skeleton);
    if (!layout.ok()) throw std::runtime_error(layout.status().to_string());
    style.layout = *layout;
    std::vector<motion::Clip> clips;
    for (int k = 0; k < 3; ++k) {
        const motion::Motion walk = procedural_walk(skeleton, 120, 30.0, 1.0 + 0.2 * k, 0.1 * k, k);
        auto encoded = motion::encode_motion(style.layout, walk);
        if (!encoded.ok()) throw std::runtime_error(encoded.status().to_string());
        motion::ClipOptions options;
        options.frames = static_cast<int>(frames);
        auto sliced = motion::slice_clips(*encoded, style.layout, options, "walk");
        clips.insert(clips.end(), sliced.begin(), sliced.end());
    }
    auto stats = motion::compute_standardization(clips, style.layout);
    if (!stats.ok()) throw std::runtime_error(stats.status().to_string());
    style.standardization = *stats;
    auto config =
        model::preset_config("tiny", style.layout.feature_dim(), style.layout.condition_dim());
    if (!config.ok()) throw std::runtime_error(config.status().to_string());
    config->frames = frames;
    torch::manual_seed(seed);
    style.denoiser = model::Denoiser(*config);
    style.denoiser->eval();
    model::freeze(*style.denoiser);
    return style;
}

}  // namespace sb::test
