#include "common/bundle/bundle_check.h"

#include <cmath>
#include <cstring>

#include "common/io/safetensors.h"
#include "common/util/digest.h"
#include "common/util/fs.h"

namespace sb::bundle {

namespace {

Status refuse(std::string message) { return Status::invalid_argument(std::move(message)); }

Status check_finite(std::string_view weights, const SafetensorsHeader& header) {
    for (const TensorInfo& tensor : header.tensors) {
        std::string_view bytes = tensor_bytes(weights, header, tensor);
        for (size_t i = 0; i + 4 <= bytes.size(); i += 4) {
            float value = 0;
            std::memcpy(&value, bytes.data() + i, 4);
            if (!std::isfinite(value)) {
                return refuse("weights: tensor '" + tensor.name +
                              "' holds a non-finite value at "
                              "element " +
                              std::to_string(i / 4) + " (a diverged training run?)");
            }
        }
    }
    return {};
}

}  // namespace

Status check_adapter_base(const model::Manifest& adapter, const model::Manifest& base) {
    std::string difference = model::describe_base_mismatch(adapter, base);
    if (!difference.empty()) return refuse(difference);
    return {};
}

Result<CheckedBundle> check_bundle_contents(std::string_view manifest_bytes,
                                            std::string_view weights_bytes) {
    if (manifest_bytes.size() > kMaxBundleManifestBytes) {
        return refuse("manifest of " + std::to_string(manifest_bytes.size()) +
                      " bytes is over the limit of " + std::to_string(kMaxBundleManifestBytes));
    }
    if (weights_bytes.size() > kMaxBundleWeightsBytes) {
        return refuse("weights of " + std::to_string(weights_bytes.size()) +
                      " bytes are over the limit of " + std::to_string(kMaxBundleWeightsBytes));
    }
    Result<model::Manifest> manifest = model::parse_manifest(manifest_bytes);
    if (!manifest.ok()) return refuse("manifest: " + manifest.status().message());
    if (model::serialize_manifest(*manifest) != manifest_bytes) {
        return refuse(
            "manifest: bytes are not the canonical serialization of its content "
            "(extra whitespace, reordered keys or reformatted numbers carry data that "
            "is not part of the model)");
    }
    if (!manifest->site || !manifest->published_at) {
        return refuse(
            "manifest: 'site' and 'published_at' must be set (site_trainer publish "
            "fills and signs them)");
    }
    CheckedBundle checked;
    checked.site = manifest->site.value_or("");
    checked.published_at = manifest->published_at.value_or(0);
    checked.manifest_sha256 = util::sha256_hex(manifest_bytes);
    checked.weights_sha256 = util::sha256_hex(weights_bytes);
    checked.weights_bytes = weights_bytes.size();
    if (checked.weights_sha256 != manifest->weights_sha256) {
        return refuse("weights: SHA-256 " + checked.weights_sha256 +
                      " differs from the manifest's weights_sha256 " + manifest->weights_sha256 +
                      " (damaged or swapped weights)");
    }
    Result<SafetensorsHeader> header = parse_safetensors(weights_bytes);
    if (!header.ok()) return refuse("weights: " + header.status().message());
    if (!header->metadata.empty()) {
        return refuse("weights: the safetensors header carries __metadata__ (" +
                      std::to_string(header->metadata.size()) +
                      " entries); free text is not accepted in a bundle");
    }
    SB_RETURN_IF_ERROR(model::check_weights(*header, *manifest));
    SB_RETURN_IF_ERROR(check_finite(weights_bytes, *header));
    checked.manifest = std::move(*manifest);
    return checked;
}

Result<CheckedBundle> check_bundle(std::string_view manifest_bytes, std::string_view signature,
                                   std::string_view weights_bytes, const Ed25519PublicKey& site_key,
                                   std::string_view site) {
    if (signature.size() != kBundleSignatureBytes) {
        return refuse("manifest.sig is " + std::to_string(signature.size()) +
                      " bytes; an Ed25519 signature is exactly 64");
    }
    Ed25519Signature raw{};
    std::memcpy(raw.data(), signature.data(), raw.size());
    if (manifest_bytes.size() > kMaxBundleManifestBytes ||
        !ed25519_verify(site_key, manifest_bytes, raw)) {
        return Status::permission_denied(
            "manifest.sig does not verify with the Ed25519 key registered for '" +
            std::string(site) + "' (manifest altered after signing, or signed with another key)");
    }
    SB_ASSIGN_OR_RETURN(CheckedBundle checked,
                        check_bundle_contents(manifest_bytes, weights_bytes));
    if (checked.site != site) {
        return Status::permission_denied("the manifest names site '" + checked.site +
                                         "' but it comes from '" + std::string(site) + "'");
    }
    return checked;
}

Result<CheckedBundle> check_bundle_dir(const std::filesystem::path& dir,
                                       const Ed25519PublicKey& site_key, std::string_view site) {
    SB_ASSIGN_OR_RETURN(std::string manifest,
                        util::read_file(dir / kManifestFile, kMaxBundleManifestBytes));
    SB_ASSIGN_OR_RETURN(std::string signature,
                        util::read_file(dir / kSignatureFile, kBundleSignatureBytes));
    SB_ASSIGN_OR_RETURN(std::string weights,
                        util::read_file(dir / kWeightsFile, kMaxBundleWeightsBytes));
    return check_bundle(manifest, signature, weights, site_key, site);
}

Result<SignedBundle> sign_bundle(std::string_view manifest_bytes, std::string weights,
                                 const Ed25519SecretKey& secret, const Ed25519PublicKey& public_key,
                                 std::string_view site, int64_t published_at_ms) {
    Result<model::Manifest> manifest = model::parse_manifest(manifest_bytes);
    if (!manifest.ok()) return manifest.status().with_prefix("manifest.json");
    manifest->site = std::string(site);
    manifest->published_at = published_at_ms;
    SignedBundle bundle;
    bundle.manifest = model::serialize_manifest(*manifest);
    bundle.style = manifest->style;
    SB_ASSIGN_OR_RETURN(Ed25519Signature signature, ed25519_sign(secret, bundle.manifest));
    bundle.signature.assign(reinterpret_cast<const char*>(signature.data()), signature.size());
    bundle.weights = std::move(weights);
    Result<CheckedBundle> checked =
        check_bundle(bundle.manifest, bundle.signature, bundle.weights, public_key, site);
    if (!checked.ok()) {
        return checked.status().with_prefix("this model would be refused by the coordinator");
    }
    return bundle;
}

}  // namespace sb::bundle
