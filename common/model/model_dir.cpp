#include "common/model/model_dir.h"

#include <torch/torch.h>

#include <algorithm>

#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"

namespace sb::model {

namespace {

std::string shape_text(const std::vector<int64_t>& shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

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

BaseLocator base_link_locator(const std::filesystem::path& adapter_dir) {
    return [adapter_dir](const AdapterRecord& adapter) -> Result<std::filesystem::path> {
        const std::filesystem::path link = adapter_dir / kBaseLinkFileName;
        std::error_code ec;
        if (!std::filesystem::exists(link, ec)) {
            return Status::not_found(adapter_dir.string() + " is an adapter of base '" +
                                     adapter.base + "' (" + adapter.base_sha256.substr(0, 12) +
                                     ") and has no " + kBaseLinkFileName +
                                     ": give the base's directory (--base DIR)");
        }
        SB_ASSIGN_OR_RETURN(std::string text, util::read_file(link, 1u << 16));
        auto document = json::parse(text);
        if (!document.ok()) return document.status().with_prefix(link.string());
        if (!document->is_object()) return Status::corrupt(link.string() + ": not an object");
        auto path = json::get_string(document->as_object(), "path");
        if (!path.ok()) return path.status().with_prefix(link.string());
        return std::filesystem::path(*path);
    };
}

BaseLocator fixed_base_locator(const std::filesystem::path& base_dir) {
    return [base_dir](const AdapterRecord&) -> Result<std::filesystem::path> { return base_dir; };
}

Status write_base_link(const std::filesystem::path& dir, const std::filesystem::path& base_dir,
                       const Manifest& base) {
    std::error_code ec;
    std::filesystem::path absolute = std::filesystem::absolute(base_dir, ec);
    if (ec) absolute = base_dir;
    json::Object link;
    link["path"] = absolute.lexically_normal().string();
    link["base_sha256"] = base_digest(base);
    return util::write_file_atomic(dir / kBaseLinkFileName, json::dump_pretty(link) + "\n");
}

Result<StyleCondition> adapter_style(const bundle::TensorMap& tensors,
                                     const DenoiserConfig& architecture, AdapterKind kind) {
    const auto expected = adapter_tensors(architecture, kind);
    if (tensors.size() != expected.size()) {
        return Status::invalid_argument("adapter: " + std::to_string(tensors.size()) +
                                        " tensors, a " + std::string(adapter_kind_name(kind)) +
                                        " adapter has " + std::to_string(expected.size()));
    }
    for (const auto& [name, shape] : expected) {
        auto it = tensors.find(name);
        if (it == tensors.end() || it->second.scalar_type() != at::kFloat ||
            it->second.sizes() != at::IntArrayRef(shape)) {
            return Status::invalid_argument("adapter: tensor '" + name + "' is missing or not " +
                                            "float32 of shape " + shape_text(shape));
        }
    }
    StyleCondition style;
    style.embedding = tensors.at("style_embedding").unsqueeze(0);  // [1, d]
    if (kind == AdapterKind::kFilm || kind == AdapterKind::kLowRank) {
        style.film_scale = tensors.at("film_scale").unsqueeze(0);  // [1, L, 3, d]
        style.film_shift = tensors.at("film_shift").unsqueeze(0);
    }
    if (kind == AdapterKind::kLowRank) {
        style.ff_down = tensors.at("ff_down").unsqueeze(0);    // [1, L, r, ff]
        style.ff_up = tensors.at("ff_up").unsqueeze(0);        // [1, L, d, r]
        style.out_down = tensors.at("out_down").unsqueeze(0);  // [1, r, d]
        style.out_up = tensors.at("out_up").unsqueeze(0);      // [1, F, r]
    }
    return style;
}

bundle::TensorMap adapter_tensor_map(const StyleCondition& style) {
    bundle::TensorMap tensors;
    tensors.emplace("style_embedding", style.embedding.detach().reshape({-1}).contiguous());
    if (style.film_scale.defined()) {
        tensors.emplace("film_scale", style.film_scale.detach().squeeze(0).contiguous());
        tensors.emplace("film_shift", style.film_shift.detach().squeeze(0).contiguous());
    }
    if (style.ff_down.defined()) {
        tensors.emplace("ff_down", style.ff_down.detach().squeeze(0).contiguous());
        tensors.emplace("ff_up", style.ff_up.detach().squeeze(0).contiguous());
        tensors.emplace("out_down", style.out_down.detach().squeeze(0).contiguous());
        tensors.emplace("out_up", style.out_up.detach().squeeze(0).contiguous());
    }
    return tensors;
}

Result<LoadedModel> bind_base_style(const LoadedModel& base, const std::string& style) {
    if (base.manifest.kind != ModelKind::kBase) {
        return Status::invalid_argument("'" + base.manifest.style + "' is not a base model");
    }
    const auto& styles = base.manifest.base_styles;
    auto it = std::find(styles.begin(), styles.end(), style);
    if (it == styles.end()) {
        return Status::not_found("base '" + base.manifest.style + "' has no style '" + style + "'");
    }
    SB_ASSIGN_OR_RETURN(Denoiser denoiser, make_frozen_denoiser(base.manifest.architecture,
                                                                parameter_tensors(*base.denoiser)));
    denoiser->set_style(denoiser->table_style(1 + (it - styles.begin())));
    LoadedModel bound;
    bound.manifest = base.manifest;
    bound.denoiser = denoiser;
    bound.layout = base.layout;
    bound.standardization = base.standardization;
    return bound;
}

Result<LoadedModel> load_model_dir(const std::filesystem::path& dir,
                                   const BaseLocator& locate_base) {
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
    int64_t elements = 0;
    for (const auto& [name, shape] : expected_weights(*manifest)) {
        int64_t n = 1;
        for (int64_t size : shape) n *= size;
        elements += n;
    }
    bundle::SafetensorsLimits limits;
    limits.max_data_bytes = static_cast<uint64_t>(elements) * 8 + (1u << 20);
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
    if (Status s = check_weights(*header, *manifest); !s.ok()) {
        return s.with_prefix(weights_path.string());
    }
    auto tensors = bundle::deserialize_tensors(*weights_bytes, limits);
    if (!tensors.ok()) return tensors.status().with_prefix(weights_path.string());

    LoadedModel loaded;
    if (manifest->kind == ModelKind::kAdapter) {
        const AdapterRecord& record = *manifest->adapter;
        SB_ASSIGN_OR_RETURN(AdapterKind kind, parse_adapter_kind(record.kind));
        const BaseLocator locate = locate_base ? locate_base : base_link_locator(dir);
        SB_ASSIGN_OR_RETURN(std::filesystem::path base_dir, locate(record));
        auto base = load_model_dir(base_dir);
        if (!base.ok()) return base.status().with_prefix("base of adapter " + dir.string());
        if (std::string difference = describe_base_mismatch(*manifest, base->manifest);
            !difference.empty()) {
            return Status::invalid_argument(manifest_path.string() + ": " + difference +
                                            " (base read from " + base_dir.string() + ")");
        }
        auto style = adapter_style(*tensors, manifest->architecture, kind);
        if (!style.ok()) return style.status().with_prefix(weights_path.string());
        base->denoiser->set_style(*style);
        loaded.denoiser = base->denoiser;
        loaded.base = std::move(base->manifest);
        loaded.base_dir = base_dir;
        loaded.layout = manifest->layout;
        loaded.standardization = manifest->standardization;
        loaded.manifest = std::move(*manifest);
        return loaded;
    }
    auto denoiser = make_frozen_denoiser(manifest->architecture, *tensors);
    if (!denoiser.ok()) return denoiser.status().with_prefix(weights_path.string());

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
    SB_RETURN_IF_ERROR(check_weights(*header, manifest));
    manifest.weights_sha256 = util::sha256_hex(weights_bytes);
    SB_RETURN_IF_ERROR(validate(manifest));
    SB_RETURN_IF_ERROR(util::ensure_directory(dir));
    SB_RETURN_IF_ERROR(util::write_file_atomic(dir / kWeightsFileName, weights_bytes));
    return util::write_file_atomic(dir / kManifestFileName, serialize_manifest(manifest));
}

}  // namespace sb::model
