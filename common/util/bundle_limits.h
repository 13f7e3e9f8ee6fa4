#pragma once

#include <cstdint>

// The size limits of a model bundle (manifest.json, manifest.sig, weights.safetensors), in one
// place for everything that writes, sends, receives or checks one: the manifest codec
// (model/manifest.h), the wire protocol (net/protocol.h) and the bundle check
// (bundle/bundle_check.h) refer to these. In the bottom layer so that each of them can.
namespace sb::bundle_limits {

constexpr uint64_t kMaxManifestBytes = uint64_t{1} << 20;  // a 200-joint skeleton needs ~60 KB
constexpr uint64_t kSignatureBytes = 64;                   // Ed25519
constexpr uint64_t kMaxWeightsBytes = uint64_t{2}
                                      << 30;  // 2 GiB (the paper preset: 29 M floats, 116 MB)

}  // namespace sb::bundle_limits
