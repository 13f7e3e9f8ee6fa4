// Fuzzes the strict manifest reader: it must never crash, hang or allocate without bound, and
// whatever it accepts must be valid, serialize, and read back to the same manifest. Accepted
// architectures must also give a bounded expected_tensors() (what the coordinator computes next).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/model/config.h"
#include "common/model/manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    auto manifest = sb::model::parse_manifest(text);
    if (!manifest.ok()) return 0;
    if (!sb::model::validate(*manifest).ok()) std::abort();
    auto again = sb::model::parse_manifest(sb::model::serialize_manifest(*manifest));
    if (!again.ok() || !(*again == *manifest)) std::abort();
    if (sb::model::parameter_count(manifest->architecture) >
        sb::model::DenoiserConfigLimits::kMaxParameters) {
        std::abort();
    }
    return 0;
}
