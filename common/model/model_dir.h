#pragma once

#include <filesystem>
#include <string>

#include "common/io/safetensors_torch.h"
#include "common/model/denoiser.h"
#include "common/model/manifest.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/util/status.h"

// A model directory: manifest.json (manifest.h) + weights.safetensors (the EMA weights).
// `site_trainer train` writes one; sample, publish, the coordinator and transfer read one.
namespace sb::model {

inline constexpr const char* kManifestFileName = "manifest.json";
inline constexpr const char* kWeightsFileName = "weights.safetensors";

// A model ready to denoise: eval mode, parameters frozen (requires_grad false), so sampling and
// KMCG build graphs through the motion only.
struct LoadedModel {
    Manifest manifest;
    Denoiser denoiser{nullptr};
    motion::FeatureLayout layout;             // = manifest.layout
    motion::Standardization standardization;  // = manifest.standardization
};

// Reads and checks a model directory: the manifest strictly (manifest.h), the weights file's
// SHA-256 against the manifest, every tensor's name, dtype and shape against the architecture
// (check_weights: extra, missing and reshaped tensors are refused). Errors name the file.
Result<LoadedModel> load_model_dir(const std::filesystem::path& dir);

// Writes `weights` (name -> tensor, as parameter_shapes) to dir/weights.safetensors and the
// manifest, with weights_sha256 filled in, to dir/manifest.json; both atomically, weights
// first. Creates `dir` if needed. Refuses weights that do not match the architecture.
Status save_model_dir(const std::filesystem::path& dir, Manifest manifest,
                      const bundle::TensorMap& weights);

// The module's parameters by name (detached views, not copies).
bundle::TensorMap parameter_tensors(const torch::nn::Module& module);
// Copies `weights` into the module's parameters; every parameter must be present with its
// shape and dtype float32, and nothing else.
Status load_parameters(torch::nn::Module& module, const bundle::TensorMap& weights);

// A denoiser of `architecture` holding `weights`, in eval mode and frozen.
Result<Denoiser> make_frozen_denoiser(const DenoiserConfig& architecture,
                                      const bundle::TensorMap& weights);

}  // namespace sb::model
