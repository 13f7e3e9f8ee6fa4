#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/motion/features.h"

// Real model directories for transfer tests without the cost of training: the layout and
// standardization come from real BVH files (synth_motion output), the weights are a seeded,
// untrained tiny denoiser, written with model::save_model_dir (as `site_trainer train` does).
namespace sb::test {

// Writes `count` synthetic walks of `style` (synth_motion) to `dir`; `frames` per file at `fps`.
void write_synth_walks(const std::filesystem::path& dir, const std::string& style, int count,
                       uint64_t seed, int frames = 200, double fps = 30);

// A model directory `model_dir` for `style` whose layout/standardization come from the BVH files
// in `data_dir` (contact joints as given, or found by name when empty).
void write_untrained_model(const std::filesystem::path& model_dir, const std::string& style,
                           const std::filesystem::path& data_dir, uint64_t seed,
                           const std::vector<std::string>& contact_joints = {});

// store/models/<style>/<version>/ from an untrained model on `data_dir`'s files.
std::filesystem::path add_store_model(const std::filesystem::path& store, const std::string& style,
                                      int version, const std::filesystem::path& data_dir,
                                      uint64_t seed,
                                      const std::vector<std::string>& contact_joints = {});

}  // namespace sb::test
