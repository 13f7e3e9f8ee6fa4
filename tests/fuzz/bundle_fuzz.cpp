// Fuzzes the coordinator's bundle acceptance (common/bundle/bundle_check.h) past the manifest
// reader: for a manifest that parses, the harness builds weights of exactly the architecture's
// tensors and then damages them, so the safetensors header, tensor and value checks all run on
// hostile bytes. Nothing may crash, and an accepted bundle must be what the checks promise.
//
// Input: [flags][manifest length, 2 bytes LE][manifest][mutations: (position 2 bytes LE, xor)...]
//   flags bit 0: re-serialize the manifest canonically; bit 1: fix its weights digest;
//   bit 2: fill site and published_at.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <string>
#include <string_view>

#include "common/bundle/bundle_check.h"
#include "common/io/safetensors.h"
#include "common/model/config.h"
#include "common/model/manifest.h"
#include "common/util/digest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size < 3) return 0;
    const uint8_t flags = data[0];
    size_t manifest_length = data[1] | (static_cast<size_t>(data[2]) << 8);
    std::string_view rest(reinterpret_cast<const char*>(data) + 3, size - 3);
    manifest_length = std::min(manifest_length, rest.size());
    std::string manifest(rest.substr(0, manifest_length));
    std::string_view mutations = rest.substr(manifest_length);

    std::string weights;
    auto parsed = sb::model::parse_manifest(manifest);
    if (parsed.ok() && sb::model::parameter_count(parsed->architecture) <= 100000) {
        auto expected = sb::model::expected_tensors(parsed->architecture);
        std::map<std::string, std::string> storage;
        std::map<std::string, sb::bundle::TensorBytes> tensors;
        for (const auto& [name, shape] : expected) {
            int64_t count = 1;
            for (int64_t d : shape) count *= d;
            storage[name] = std::string(static_cast<size_t>(count) * 4, '\0');
            tensors[name] = {sb::bundle::DType::kF32, shape, storage[name]};
        }
        auto written = sb::bundle::write_safetensors(tensors);
        if (!written.ok()) std::abort();  // the architecture's own tensors must serialize
        weights = std::move(*written);
        for (size_t i = 0; i + 3 <= mutations.size() && !weights.empty(); i += 3) {
            size_t at = (static_cast<uint8_t>(mutations[i]) |
                         (static_cast<size_t>(static_cast<uint8_t>(mutations[i + 1])) << 8)) %
                        weights.size();
            weights[at] = static_cast<char>(weights[at] ^ mutations[i + 2]);
        }
        if (flags & 4) {
            parsed->site = "fuzz-site";
            parsed->published_at = 1700000000000;
        }
        if (flags & 2) parsed->weights_sha256 = sb::util::sha256_hex(weights);
        if (flags & 1) manifest = sb::model::serialize_manifest(*parsed);
    } else {
        weights = std::string(mutations);
    }
    auto checked = sb::bundle::check_bundle_contents(manifest, weights);
    if (checked.ok()) {
        if (checked->weights_sha256 != sb::util::sha256_hex(weights) ||
            checked->manifest.weights_sha256 != checked->weights_sha256 ||
            sb::model::serialize_manifest(checked->manifest) != manifest || checked->site.empty()) {
            std::abort();
        }
    }
    return 0;
}
