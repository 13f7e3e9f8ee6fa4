// Fuzzes the parsers of the coordinator's signed statements a peer saves and an auditor reads
// back (common/net/protocol.h: transfer receipts, audit heads, publish receipts): they must never
// crash, hang or allocate without bound, and whatever they accept must serialize back to an
// object that parses to the same fields, so the signed bytes a verifier recomputes are stable.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "common/net/protocol.h"
#include "common/util/json.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    auto object = sb::net::parse_statement(text);
    if (!object.ok()) return 0;
    const sb::json::Value value(*object);
    if (auto receipt = sb::net::transfer_receipt_from_json(value); receipt.ok()) {
        auto again = sb::net::transfer_receipt_from_json(
            sb::json::Value(sb::net::transfer_receipt_to_json(*receipt)));
        if (!again.ok() ||
            sb::net::transfer_receipt_signed_bytes(*again) !=
                sb::net::transfer_receipt_signed_bytes(*receipt) ||
            again->signature != receipt->signature) {
            std::abort();
        }
    }
    if (auto head = sb::net::audit_head_from_json(value); head.ok()) {
        auto again =
            sb::net::audit_head_from_json(sb::json::Value(sb::net::audit_head_to_json(*head)));
        if (!again.ok() ||
            sb::net::audit_head_signed_bytes(*again) != sb::net::audit_head_signed_bytes(*head)) {
            std::abort();
        }
    }
    if (auto receipt = sb::net::publish_receipt_from_json(value); receipt.ok()) {
        auto again = sb::net::publish_receipt_from_json(
            sb::json::Value(sb::net::publish_receipt_to_json(*receipt)));
        if (!again.ok() ||
            sb::net::receipt_signed_bytes(*again) != sb::net::receipt_signed_bytes(*receipt) ||
            again->signature != receipt->signature ||
            again->coordinator_key != receipt->coordinator_key) {
            std::abort();
        }
    }
    return 0;
}
