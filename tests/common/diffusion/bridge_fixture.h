#pragma once

#include <string>

#include "common/diffusion/bridge.h"
#include "common/model/config.h"
#include "common/motion/dataset.h"
#include "common/motion/motion.h"

// Style models for bridge tests: a real (untrained, seeded) tiny denoiser on a real layout.
namespace sb::test {

// The skeleton of tests/data/bvh/valid/crlf_tabs_cm_zxy.bvh (hips, legs, spine, feet).
motion::Skeleton test_skeleton();

// A walk-like motion: the root moves forward at `speed` m/s turning at `turn` rad/s, bobbing;
// every joint swings about x and z with its own phase.
motion::Motion procedural_walk(const motion::Skeleton& skeleton, int frames, double fps,
                               double speed = 1.2, double turn = 0.3, double phase = 0.0);

struct TinyStyle {
    motion::FeatureLayout layout;
    motion::Standardization standardization;
    model::Denoiser denoiser{nullptr};
    diffusion::StyleModel view(const std::string& style) const {
        return {style, denoiser, &layout, &standardization};
    }
};
// An untrained tiny-preset model with weights from `seed`, standardization from walks.
TinyStyle make_tiny_style(const motion::Skeleton& skeleton, uint64_t seed, int64_t frames = 60);

}  // namespace sb::test
