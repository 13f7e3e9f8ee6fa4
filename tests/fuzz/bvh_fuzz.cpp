// Fuzzes the BVH reader with untrusted bytes: it must never crash, hang or allocate without
// bound; every error must name the file; and every motion it accepts must be writable as BVH
// that reads back with the same number of frames.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/motion/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    auto motion = sb::motion::parse_bvh(text, "fuzz.bvh");
    if (!motion.ok()) {
        if (motion.status().message().rfind("fuzz.bvh", 0) != 0) std::abort();
        return 0;
    }
    if (!motion->validate().ok()) std::abort();
    auto written = sb::motion::format_bvh(*motion);
    if (!written.ok()) std::abort();
    auto again = sb::motion::parse_bvh(*written, "again.bvh");
    if (!again.ok() || again->frames() != motion->frames()) std::abort();
    return 0;
}
