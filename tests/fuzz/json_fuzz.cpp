// Fuzzes the strict JSON reader: it must never crash, hang or allocate without bound, and
// whatever it accepts must dump to a canonical form that parses back to the same value.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/util/json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    auto value = sb::json::parse(text);
    if (!value.ok()) return 0;
    std::string canonical = sb::json::dump(*value);
    auto again = sb::json::parse(canonical);
    if (!again.ok() || !(*again == *value) || sb::json::dump(*again) != canonical) std::abort();
    return 0;
}
