#pragma once

#include <filesystem>
#include <functional>
#include <optional>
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
// An adapter trained at a site names its base's directory here ({"path", "base_sha256"}), so
// the site's own commands (sample, audit, publish) find it. Local: never part of a bundle.
inline constexpr const char* kBaseLinkFileName = "base.json";

// A model ready to denoise: eval mode, parameters frozen (requires_grad false), so sampling and
// KMCG build graphs through the motion only. An adapter's denoiser is its base's network bound
// to the adapter's style (Denoiser::set_style); a base's is bound to no style (the null style).
struct LoadedModel {
    Manifest manifest;
    Denoiser denoiser{nullptr};
    motion::FeatureLayout layout;             // = manifest.layout
    motion::Standardization standardization;  // = manifest.standardization
    std::optional<Manifest> base;             // an adapter's base
    std::filesystem::path base_dir;           // where that base was read
};

// Where an adapter's base directory is, given the adapter's record (manifest.h AdapterRecord).
using BaseLocator = std::function<Result<std::filesystem::path>(const AdapterRecord& adapter)>;
// The locator of a site's adapter directory: its base.json. NotFound naming the way out when
// there is none.
BaseLocator base_link_locator(const std::filesystem::path& adapter_dir);
// A locator that always answers `base_dir` (a --base flag).
BaseLocator fixed_base_locator(const std::filesystem::path& base_dir);
// Writes dir/base.json for an adapter trained on `base` read from `base_dir` (atomically).
Status write_base_link(const std::filesystem::path& dir, const std::filesystem::path& base_dir,
                       const Manifest& base);

// Reads and checks a model directory: the manifest strictly (manifest.h), the weights file's
// SHA-256 against the manifest, every tensor's name, dtype and shape against what the manifest's
// kind implies (check_weights: extra, missing and reshaped tensors are refused). An adapter
// also loads its base (from `locate_base`, default: the adapter directory's base.json), which
// must be the base its record names (describe_base_mismatch). Errors name the file.
Result<LoadedModel> load_model_dir(const std::filesystem::path& dir,
                                   const BaseLocator& locate_base = {});

// A base bound to one of its public styles (by name), as a model of that style.
Result<LoadedModel> bind_base_style(const LoadedModel& base, const std::string& style);

// An adapter's tensors (adapter_tensors names) as the style they give the base, and back.
Result<StyleCondition> adapter_style(const bundle::TensorMap& tensors,
                                     const DenoiserConfig& architecture, AdapterKind kind);
bundle::TensorMap adapter_tensor_map(const StyleCondition& style);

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
