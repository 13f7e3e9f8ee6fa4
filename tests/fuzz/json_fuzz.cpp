// Fuzzes the strict JSON reader: it must never crash, hang or allocate without bound, and
// whatever it accepts must dump to a canonical form that parses back to the same value. And the
// writer: any bytes as a string value (a peer's, a file's) dump to valid UTF-8 that parses back.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/util/json.h"
#include "common/util/utf8.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    sb::json::Object raw;
    raw["bytes"] = std::string(text);
    auto written = sb::json::parse(sb::json::dump(sb::json::Value(raw)));
    if (!written.ok()) std::abort();
    const std::string& back = written->as_object().at("bytes").as_string();
    if (back.size() < text.size()) std::abort();  // nothing is dropped, only replaced
    for (size_t i = 0; i < back.size();) {
        size_t n = sb::util::utf8_sequence_length(back, i);
        if (n == 0) std::abort();
        i += n;
    }
    auto value = sb::json::parse(text);
    if (!value.ok()) return 0;
    std::string canonical = sb::json::dump(*value);
    auto again = sb::json::parse(canonical);
    if (!again.ok() || !(*again == *value) || sb::json::dump(*again) != canonical) std::abort();
    return 0;
}
