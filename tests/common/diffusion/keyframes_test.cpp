#include "common/diffusion/keyframes.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

using sb::diffusion::keyframe_count;
using sb::diffusion::KeyframeOptions;
using sb::diffusion::select_keyframes;
using sb::diffusion::summed_joint_acceleration;

namespace {

// A 3-joint "walker": root translating with a wobble, limbs swinging at different rates, so
// accelerations peak irregularly.
std::vector<double> walker(size_t frames, double dx = 0.0, double dy = 0.0, double dz = 0.0) {
    std::vector<double> p(frames * 3 * 3);
    for (size_t t = 0; t < frames; ++t) {
        const double s = static_cast<double>(t) / 30.0;
        const double root[3] = {1.2 * s + dx, 0.9 + 0.03 * std::sin(7.0 * s) + dy, dz};
        for (size_t a = 0; a < 3; ++a) p[(t * 3 + 0) * 3 + a] = root[a];
        p[(t * 3 + 1) * 3 + 0] = root[0] + 0.3 * std::sin(5.0 * s);
        p[(t * 3 + 1) * 3 + 1] = root[1] - 0.8;
        p[(t * 3 + 1) * 3 + 2] = root[2] + 0.1;
        p[(t * 3 + 2) * 3 + 0] = root[0] + 0.25 * std::sin(3.1 * s + 1.0) * std::sin(0.7 * s);
        p[(t * 3 + 2) * 3 + 1] = root[1] + 0.5;
        p[(t * 3 + 2) * 3 + 2] = root[2] + 0.2 * std::cos(4.3 * s);
    }
    return p;
}

}  // namespace

TEST_CASE("keyframes: K per 150 frames, limited by what fits min_gap apart", "[diffusion]") {
    const KeyframeOptions options;  // 5 per 150, gap 15
    CHECK(keyframe_count(150, options) == 5);
    CHECK(keyframe_count(300, options) == 10);
    CHECK(keyframe_count(60, options) == 2);
    CHECK(keyframe_count(10, options) == 1);
    CHECK(keyframe_count(0, options) == 0);
    KeyframeOptions dense{.per_150_frames = 50.0, .min_gap = 15};
    CHECK(keyframe_count(150, dense) == 10);  // frames 0, 15, ..., 135
}

TEST_CASE("keyframes: sorted, spaced, and at local maxima of the summed acceleration",
          "[diffusion]") {
    const size_t frames = 300;
    const auto positions = walker(frames);
    const auto saliency = summed_joint_acceleration(positions, frames, 3, 30.0);
    const KeyframeOptions options;
    const auto keys = select_keyframes(saliency, options);
    REQUIRE(keys.size() == 10);
    for (size_t i = 1; i < keys.size(); ++i) CHECK(keys[i] - keys[i - 1] >= options.min_gap);
    for (int t : keys) {
        REQUIRE(t >= 1);
        REQUIRE(t + 1 < static_cast<int>(frames));
        CHECK(saliency[static_cast<size_t>(t)] > saliency[static_cast<size_t>(t - 1)]);
        CHECK(saliency[static_cast<size_t>(t)] >= saliency[static_cast<size_t>(t + 1)]);
    }
    // The most salient peak of the whole motion is always among them.
    int best = 1;
    for (int t = 1; t + 1 < static_cast<int>(frames); ++t) {
        if (saliency[static_cast<size_t>(t)] > saliency[static_cast<size_t>(best)]) best = t;
    }
    CHECK(std::find(keys.begin(), keys.end(), best) != keys.end());
}

TEST_CASE("keyframes: invariant to a global translation of the motion", "[diffusion]") {
    const size_t frames = 150;
    const auto a = summed_joint_acceleration(walker(frames), frames, 3, 30.0);
    const auto b = summed_joint_acceleration(walker(frames, 12.5, -3.0, 40.0), frames, 3, 30.0);
    CHECK(select_keyframes(a, {}) == select_keyframes(b, {}));
    for (size_t t = 0; t < frames; ++t) CHECK(a[t] == Approx(b[t]).margin(1e-6));
}

TEST_CASE("keyframes: too few peaks fall back to block maxima", "[diffusion]") {
    // A constant-velocity glide has no acceleration at all: one keyframe per block, centred.
    std::vector<double> flat(150, 0.0);
    const auto keys = select_keyframes(flat, {});
    REQUIRE(keys.size() == 5);
    for (size_t i = 0; i < keys.size(); ++i) {
        CHECK(keys[i] >= static_cast<int>(i) * 30);
        CHECK(keys[i] < static_cast<int>(i + 1) * 30);
    }
    // One real peak is kept and the other blocks are filled around it, keeping the gap.
    std::vector<double> one_peak(150, 0.0);
    one_peak[40] = 5.0;
    one_peak[41] = 1.0;
    const auto mixed = select_keyframes(one_peak, {});
    REQUIRE(mixed.size() == 5);
    CHECK(std::find(mixed.begin(), mixed.end(), 40) != mixed.end());
    for (size_t i = 1; i < mixed.size(); ++i) CHECK(mixed[i] - mixed[i - 1] >= 15);
}

TEST_CASE("keyframes: the same input always gives the same frames", "[diffusion]") {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> noisy(450);
    for (double& v : noisy) v = u(rng);
    const auto keys = select_keyframes(noisy, {});
    CHECK(keys.size() == 15);
    CHECK(select_keyframes(noisy, {}) == keys);
}
