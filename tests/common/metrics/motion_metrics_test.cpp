#include "common/metrics/motion_metrics.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "common/motion/rotation.h"

using namespace sb::metrics;

namespace {

// Two joints: a root moving along x at `speed` m/s and a child 1 m above it swinging in z.
std::vector<double> two_joint_walk(size_t frames, double fps, double speed) {
    std::vector<double> p(frames * 2 * 3);
    for (size_t t = 0; t < frames; ++t) {
        const double time = static_cast<double>(t) / fps;
        p[(t * 2 + 0) * 3 + 0] = speed * time;
        p[(t * 2 + 0) * 3 + 1] = 0.0;
        p[(t * 2 + 1) * 3 + 0] = speed * time;
        p[(t * 2 + 1) * 3 + 1] = 1.0;
        p[(t * 2 + 1) * 3 + 2] = 0.1 * std::sin(2.0 * time);
    }
    return p;
}

}  // namespace

TEST_CASE("metrics: dynamics features are joint speeds and accelerations in SI units",
          "[metrics]") {
    const double fps = 30.0;
    const auto p = two_joint_walk(10, fps, 1.5);
    const auto rows = dynamics_features(p, 10, 2, fps);
    REQUIRE(rows.size() == 8 * 4);
    for (size_t r = 0; r < 8; ++r) {
        CHECK(rows[r * 4 + 0] == Approx(1.5).epsilon(1e-9));  // root speed, m/s
        CHECK(rows[r * 4 + 2] == Approx(0.0).margin(1e-9));   // root acceleration
        CHECK(rows[r * 4 + 3] < 0.5);                         // |d2/dt2 0.1 sin 2t| <= 0.4
        CHECK(rows[r * 4 + 1] > 1.5);                         // child moves faster
    }
    const std::vector<double> two_frames(p.begin(), p.begin() + 2 * 2 * 3);
    CHECK(dynamics_features(two_frames, 2, 2, fps).empty());
}

TEST_CASE("metrics: body-frame positions drop the path, its speed and its turns", "[metrics]") {
    // A root walking a curve at 1.4 m/s while turning 40 deg/s, carrying a rigid body whose
    // points sit at fixed offsets in the root's heading frame (the motion library's convention:
    // world = root + rotate(quat_from_heading(h), offset)), one of them swinging.
    const double fps = 30.0;
    const size_t frames = 40, joints = 3;
    std::vector<double> p(frames * joints * 3), headings(frames);
    for (size_t t = 0; t < frames; ++t) {
        const double time = static_cast<double>(t) / fps;
        headings[t] = 0.7 * time;
        const sb::motion::Quat q = sb::motion::quat_from_heading(headings[t]);
        const sb::motion::Vec3 root = {std::sin(headings[t]) * 2.0, 0.9,
                                       std::cos(headings[t]) * 2.0};
        const sb::motion::Vec3 offsets[3] = {
            {0, 0, 0}, {0.2, 0.5, 0.1}, {-0.2, -0.4, 0.3 * std::sin(3.0 * time)}};
        for (size_t j = 0; j < joints; ++j) {
            const sb::motion::Vec3 w = sb::motion::rotate(q, offsets[j]);
            p[(t * joints + j) * 3 + 0] = root.x + w.x;
            p[(t * joints + j) * 3 + 1] = root.y + w.y;
            p[(t * joints + j) * 3 + 2] = root.z + w.z;
        }
    }
    const auto body = body_frame_positions(p, frames, joints, headings);
    REQUIRE(body.size() == frames * 2 * 3);
    for (size_t t = 0; t < frames; ++t) {
        const double time = static_cast<double>(t) / fps;
        CHECK(body[(t * 2 + 0) * 3 + 0] == Approx(0.2).margin(1e-12));
        CHECK(body[(t * 2 + 0) * 3 + 1] == Approx(0.5).margin(1e-12));
        CHECK(body[(t * 2 + 0) * 3 + 2] == Approx(0.1).margin(1e-12));
        CHECK(body[(t * 2 + 1) * 3 + 2] == Approx(0.3 * std::sin(3.0 * time)).margin(1e-12));
    }
    // World speeds carry the walk; body-frame speeds only the swing (|d/dt 0.3 sin 3t| <= 0.9).
    const auto world = dynamics_features(p, frames, joints, fps);
    const auto local = dynamics_features(body, frames, joints - 1, fps);
    for (size_t r = 0; r + 2 < frames; ++r) {
        CHECK(world[r * 6 + 1] > 1.0);
        CHECK(local[r * 4 + 0] == Approx(0.0).margin(1e-9));
        CHECK(local[r * 4 + 1] <= 0.9 + 1e-9);
    }
    const std::vector<double> short_headings(frames - 1);
    CHECK_THROWS(body_frame_positions(p, frames, joints, short_headings));
}

TEST_CASE("metrics: hip-centred poses ignore where the motion is", "[metrics]") {
    const auto p = two_joint_walk(20, 30.0, 2.0);
    const std::vector<int> frames = {3, 17};
    const auto poses = hip_centred_poses(p, 20, 2, frames);
    REQUIRE(poses.size() == 2 * 6);
    CHECK(poses[0] == 0.0);
    CHECK(poses[3] == Approx(0.0).margin(1e-12));  // child x relative to root
    CHECK(poses[4] == Approx(1.0));
    CHECK(poses[6 + 5] == Approx(0.1 * std::sin(2.0 * 17.0 / 30.0)));
}

TEST_CASE("metrics: mean frame L2 averages per-frame Euclidean distances", "[metrics]") {
    const std::vector<float> a = {0, 0, 0, 0};
    const std::vector<float> b = {3, 4, 0, 1};  // frame 0: 5, frame 1: 1
    CHECK(mean_frame_l2(a, b, 2, 2) == Approx(3.0));
    CHECK(mean_frame_l2(a, a, 2, 2) == 0.0);
}

TEST_CASE("metrics: foot skating counts sliding of planted feet only", "[metrics]") {
    const double fps = 30.0;
    const size_t frames = 30;
    // Joint 0 slides on the ground at 0.6 m/s; joint 1 moves as fast but 0.5 m up in the air.
    std::vector<double> p(frames * 2 * 3, 0.0);
    for (size_t t = 0; t < frames; ++t) {
        p[(t * 2 + 0) * 3 + 0] = 0.6 * static_cast<double>(t) / fps;
        p[(t * 2 + 1) * 3 + 0] = 0.6 * static_cast<double>(t) / fps;
        p[(t * 2 + 1) * 3 + 1] = 0.5;
    }
    const std::vector<int> sliding = {0};
    const std::vector<int> flying = {1};
    CHECK(foot_skating(p, frames, 2, sliding, fps) == Approx(0.6));
    CHECK(foot_skating(p, frames, 2, flying, fps) == Approx(0.6));  // its own lowest point
    const std::vector<int> both = {0, 1};
    CHECK(foot_skating(p, frames, 2, both, fps) == Approx(0.3));  // the lifted foot is free
    // A planted foot that does not move does not skate.
    std::vector<double> still(frames * 3, 0.0);
    const std::vector<int> one = {0};
    CHECK(foot_skating(still, frames, 1, one, fps) == 0.0);
}
