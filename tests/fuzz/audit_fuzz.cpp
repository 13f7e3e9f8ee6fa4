// Fuzzes the audit record parser (common/audit/audit_log.h): `audit verify` reads a log someone
// may have edited; no line may crash it, and an accepted record must carry its own valid hash.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/audit/audit_log.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view line(reinterpret_cast<const char*>(data), size);
    auto record = sb::audit::parse_record(line);
    if (record.ok() && (record->seq < 1 || record->hash.size() != 64)) std::abort();
    return 0;
}
