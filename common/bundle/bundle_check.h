#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "common/crypto/ed25519.h"
#include "common/model/manifest.h"
#include "common/util/bundle_limits.h"
#include "common/util/status.h"

// What a site publishes: manifest.json + manifest.sig + weights.safetensors, and the strict
// checks the coordinator runs before it stores any of it (only a model crosses the boundary: no
// field, tensor or byte that could carry training data). Torch-free
// (the fuzz build runs check_bundle_contents).
//
// A bundle is accepted only if:
//   - the sizes are bounded (manifest <= 1 MiB, signature exactly 64 bytes, weights <= 2 GiB);
//   - manifest.sig is a valid Ed25519 signature of exactly the manifest bytes by the site's
//     registered key;
//   - the manifest passes model::parse_manifest (declared types, bounded sizes, no unknown field)
//     and its bytes are exactly serialize_manifest() of what was parsed (no whitespace, key-order
//     or number-format channel), it names the publishing site and carries published_at;
//   - the weights' SHA-256 is the manifest's weights_sha256;
//   - the safetensors header is valid (offsets in range, no overlap, dtype x shape = bytes), has no
//     __metadata__ (free text), and its tensors are exactly those the manifest's kind implies as
//     F32 (expected_tensors(architecture) for a style model or a base, adapter_tensors for an
//     adapter);
//   - every weight is finite.
// An adapter also needs its base (check_adapter_base), which the store, not the bundle, holds.
namespace sb::bundle {

inline constexpr const char* kManifestFile = "manifest.json";
inline constexpr const char* kSignatureFile = "manifest.sig";
inline constexpr const char* kWeightsFile = "weights.safetensors";
// The limits are common/util/bundle_limits.h's.
constexpr uint64_t kMaxBundleManifestBytes = bundle_limits::kMaxManifestBytes;
constexpr uint64_t kBundleSignatureBytes = bundle_limits::kSignatureBytes;
constexpr uint64_t kMaxBundleWeightsBytes = bundle_limits::kMaxWeightsBytes;

// Ok when `adapter` (a checked adapter bundle's manifest) belongs to `base` (a registered base's
// manifest): its record names the base by name and content digest, and its architecture,
// layout and standardization are the base's (so its tensors' shapes fit that base and no
// statistic of the site's data rides along). InvalidArgument naming the difference otherwise.
Status check_adapter_base(const model::Manifest& adapter, const model::Manifest& base);

struct CheckedBundle {
    model::Manifest manifest;
    std::string site;             // = *manifest.site
    int64_t published_at = 0;     // = *manifest.published_at, ms since the epoch
    std::string manifest_sha256;  // of the manifest bytes
    std::string weights_sha256;
    uint64_t weights_bytes = 0;
};

// Everything but the signature and the site's identity.
Result<CheckedBundle> check_bundle_contents(std::string_view manifest_bytes,
                                            std::string_view weights_bytes);

// The whole check for a bundle from `site` whose registered key is `site_key`. Errors are
// kInvalidArgument (malformed), kPermissionDenied (signature, wrong site) and name what failed.
Result<CheckedBundle> check_bundle(std::string_view manifest_bytes, std::string_view signature,
                                   std::string_view weights_bytes, const Ed25519PublicKey& site_key,
                                   std::string_view site);

// check_bundle on the three files of `dir`, reading each with its size bound.
Result<CheckedBundle> check_bundle_dir(const std::filesystem::path& dir,
                                       const Ed25519PublicKey& site_key, std::string_view site);

// ---- the site's side ---------------------------------------------------------------------------

// A bundle ready to upload: the canonical manifest (site and published_at filled), its
// signature and the weights.
struct SignedBundle {
    std::string manifest;
    std::string signature;  // 64 raw bytes
    std::string weights;
    std::string style;
};

// Makes the bundle a site publishes from its model directory's manifest.json and weights: fills
// "site" (the name the coordinator knows the site by) and "published_at", writes the manifest in
// canonical form, signs it, and runs check_bundle on the result, so a bundle the coordinator
// would refuse never leaves the site.
Result<SignedBundle> sign_bundle(std::string_view manifest_bytes, std::string weights,
                                 const Ed25519SecretKey& secret, const Ed25519PublicKey& public_key,
                                 std::string_view site, int64_t published_at_ms);

}  // namespace sb::bundle
