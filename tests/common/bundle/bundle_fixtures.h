#pragma once

#include <torch/torch.h>

#include <filesystem>
#include <string>

#include "common/io/safetensors_torch.h"
#include "common/model/config.h"
#include "common/model/model_dir.h"
#include "tests/common/model/model_fixtures.h"

// Model directories for federation tests: the legged layout, random weights of exactly the
// shapes the preset implies (what `train` writes, without the training).
namespace sb::test {

inline bundle::TensorMap random_weights(const model::DenoiserConfig& config, uint64_t seed) {
    torch::manual_seed(seed);
    bundle::TensorMap weights;
    for (const auto& [name, shape] : model::expected_tensors(config)) {
        weights[name] = torch::randn(shape, torch::kFloat32) * 0.02;
    }
    return weights;
}

// Writes manifest.json + weights.safetensors for `style` to `dir`; returns the manifest.
inline model::Manifest write_random_model(const std::filesystem::path& dir,
                                          const std::string& style, uint64_t seed = 1,
                                          const std::string& preset = "tiny") {
    model::Manifest manifest = legged_manifest(preset);
    manifest.style = style;
    manifest.training.seed = static_cast<int64_t>(seed);
    Status saved =
        model::save_model_dir(dir, manifest, random_weights(manifest.architecture, seed));
    if (!saved.ok()) throw std::runtime_error(saved.message());
    return manifest;
}

}  // namespace sb::test
