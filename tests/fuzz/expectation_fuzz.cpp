// Fuzzes what `coordinator audit verify --expect` reads (coordinator/store/expectation.h): a
// SEQ:HASH or a statement file a peer kept, then its check against a log. Neither may crash, hang
// or allocate without bound; a statement that parses is described and checked against a log of
// one record and refused (no input carries a valid signature of the fixed key here).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/crypto/ed25519.h"
#include "coordinator/store/expectation.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    auto expectation = sb::coord::parse_expectation(text);
    if (!expectation.ok()) return 0;
    (void)sb::coord::describe_expectation(*expectation);
    static const std::vector<sb::audit::Record> records = [] {
        sb::audit::Record record;
        record.seq = 1;
        record.hash = std::string(64, 'a');
        record.entry.kind = "publish-commit";
        record.entry.decision = "accepted";
        return std::vector<sb::audit::Record>{record};
    }();
    // The public key of a fixed secret: a real point, so no input can carry its signature.
    static const sb::bundle::Ed25519PublicKey key = [] {
        sb::bundle::Ed25519SecretKey secret{};
        secret.fill(7);
        auto public_key = sb::bundle::ed25519_public_of(secret);
        if (!public_key.ok()) std::abort();
        return *public_key;
    }();
    sb::Status checked = sb::coord::check_expectation(*expectation, records, key);
    // Only a bare SEQ:HASH naming record 1 with its hash can match without a signature.
    if (checked.ok() && !std::holds_alternative<sb::coord::RecordExpectation>(*expectation)) {
        std::abort();
    }
    return 0;
}
