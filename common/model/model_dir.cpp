#include "common/model/model_dir.h"

#include <torch/torch.h>

#include "common/util/digest.h"
#include "common/util/fs.h"

namespace sb::model {

namespace {

std::string shape_text(at::IntArrayRef shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

}  // namespace

bundle::TensorMap parameter_tensors(const torch::nn::Module& module) {
    bundle::TensorMap tensors;
    for (const auto& item : module.named_parameters(/*recurse=*/true)) {
        tensors.emplace(item.key(), item.value().detach());
    }
    return tensors;
}

Status load_parameters(torch::nn::Module& module, const bundle::TensorMap& weights) {
    auto parameters = module.named_parameters(/*recurse=*/true);
    for (const auto& [name, tensor] : weights) {
        if (parameters.find(name) == nullptr) {
            return Status::invalid_argument("weights: unexpected tensor '" + name + "'");
        }
    }
    torch::NoGradGuard no_grad;
    for (auto& item : parameters) {
        auto it = weights.find(item.key());
        if (it == weights.end()) {
            return Status::invalid_argument("weights: missing tensor '" + item.key() + "'");
        }
        if (it->second.scalar_type() != at::kFloat) {
            return Status::invalid_argument("weights: tensor '" + item.key() + "' is not float32");
        }
        if (it->second.sizes() != item.value().sizes()) {
            return Status::invalid_argument("weights: tensor '" + item.key() + "' has shape " +
                                            shape_text(it->second.sizes()) + ", the model needs " +
                                            shape_text(item.value().sizes()));
        }
        item.value().copy_(it->second);
    }
    return {};
}

Result<Denoiser> make_frozen_denoiser(const DenoiserConfig& architecture,
                                      const bundle::TensorMap& weights) {
    SB_RETURN_IF_ERROR(architecture.validate());
    Denoiser denoiser(architecture);
    SB_RETURN_IF_ERROR(load_parameters(*denoiser, weights));
    denoiser->eval();
    freeze(*denoiser);
    return denoiser;
}

Result<LoadedModel> load_model_dir(const std::filesystem::path& dir) {
    const std::filesystem::path manifest_path = dir / kManifestFileName;
    const std::filesystem::path weights_path = dir / kWeightsFileName;
    auto manifest_bytes = util::read_file(manifest_path, kMaxManifestBytes);
    if (!manifest_bytes.ok()) {
        return manifest_bytes.status().with_prefix("model directory " + dir.string() +
                                                   " (is it the --out of site_trainer train?)");
    }
    auto manifest = parse_manifest(*manifest_bytes);
    if (!manifest.ok()) return manifest.status().with_prefix(manifest_path.string());

    // The architecture bounds the weights file (4 bytes per parameter plus a header); twice
    // that is still read, so that check_weights can name what is extra instead of a size.
    bundle::SafetensorsLimits limits;
    limits.max_data_bytes =
        static_cast<uint64_t>(parameter_count(manifest->architecture)) * 8 + (1u << 20);
    auto weights_bytes =
        util::read_file(weights_path, 8 + limits.max_header_bytes + limits.max_data_bytes);
    if (!weights_bytes.ok()) return weights_bytes.status();
    std::string digest = util::sha256_hex(*weights_bytes);
    if (digest != manifest->weights_sha256) {
        return Status::corrupt(weights_path.string() + ": SHA-256 " + digest +
                               " does not match the manifest's " + manifest->weights_sha256 +
                               " (the weights were changed or replaced after training)");
    }
    auto header = bundle::parse_safetensors(*weights_bytes, limits);
    if (!header.ok()) return header.status().with_prefix(weights_path.string());
    if (Status s = check_weights(*header, manifest->architecture); !s.ok()) {
        return s.with_prefix(weights_path.string());
    }
    auto tensors = bundle::deserialize_tensors(*weights_bytes, limits);
    if (!tensors.ok()) return tensors.status().with_prefix(weights_path.string());
    auto denoiser = make_frozen_denoiser(manifest->architecture, *tensors);
    if (!denoiser.ok()) return denoiser.status().with_prefix(weights_path.string());

    LoadedModel loaded;
    loaded.layout = manifest->layout;
    loaded.standardization = manifest->standardization;
    loaded.manifest = std::move(*manifest);
    loaded.denoiser = std::move(*denoiser);
    return loaded;
}

Status save_model_dir(const std::filesystem::path& dir, Manifest manifest,
                      const bundle::TensorMap& weights) {
    SB_ASSIGN_OR_RETURN(std::string weights_bytes, bundle::serialize_tensors(weights));
    auto header = bundle::parse_safetensors(weights_bytes);
    if (!header.ok())
        return Status::internal("weights we wrote do not parse: " + header.status().message());
    SB_RETURN_IF_ERROR(check_weights(*header, manifest.architecture));
    manifest.weights_sha256 = util::sha256_hex(weights_bytes);
    SB_RETURN_IF_ERROR(validate(manifest));
    SB_RETURN_IF_ERROR(util::ensure_directory(dir));
    SB_RETURN_IF_ERROR(util::write_file_atomic(dir / kWeightsFileName, weights_bytes));
    return util::write_file_atomic(dir / kManifestFileName, serialize_manifest(manifest));
}

}  // namespace sb::model
