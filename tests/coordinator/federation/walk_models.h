#pragma once

#include <filesystem>
#include <string>

#include "common/model/manifest.h"
#include "common/motion/motion.h"

// Model directories and motions for federation tests that run real transfers: the legged
// skeleton of tests/common/model, standardization measured on procedural walks, a freshly
// initialised (untrained, seeded) denoiser of the tiny preset or another.
namespace sb::test {

// Writes manifest.json + weights.safetensors of `style` to `dir`.
model::Manifest write_walk_model(const std::filesystem::path& dir, const std::string& style,
                                 uint64_t seed, const std::string& preset = "tiny");
// A walk on the legged skeleton, `frames` long at 30 fps, as BVH text.
std::string walk_bvh(int frames, double phase = 0.0);

}  // namespace sb::test
