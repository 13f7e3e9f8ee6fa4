#include "common/net/statements.h"

#include <cstring>

#include "common/util/digest.h"
#include "common/util/json.h"

namespace sb::net {

namespace {

Result<std::string> sign_hex(std::string_view bytes, const bundle::Ed25519SecretKey& secret) {
    SB_ASSIGN_OR_RETURN(bundle::Ed25519Signature signature, bundle::ed25519_sign(secret, bytes));
    return util::to_hex(signature);
}

bool signature_valid(std::string_view bytes, const std::string& signature_hex,
                     const bundle::Ed25519PublicKey& key) {
    Result<std::string> raw = util::from_hex(signature_hex);
    if (!raw.ok() || raw->size() != 64) return false;
    bundle::Ed25519Signature signature{};
    std::memcpy(signature.data(), raw->data(), signature.size());
    return bundle::ed25519_verify(key, bytes, signature);
}

}  // namespace

std::string signing_key_hex(const bundle::Ed25519PublicKey& key) { return util::to_hex(key); }

Status sign_transfer_receipt(TransferReceipt& receipt, const bundle::Ed25519SecretKey& secret) {
    SB_ASSIGN_OR_RETURN(receipt.signature,
                        sign_hex(transfer_receipt_signed_bytes(receipt), secret));
    return {};
}

Status sign_audit_head(AuditHead& head, const bundle::Ed25519SecretKey& secret) {
    SB_ASSIGN_OR_RETURN(head.signature, sign_hex(audit_head_signed_bytes(head), secret));
    return {};
}

bool transfer_receipt_signature_valid(const TransferReceipt& receipt,
                                      const bundle::Ed25519PublicKey& key) {
    return signature_valid(transfer_receipt_signed_bytes(receipt), receipt.signature, key);
}

bool audit_head_signature_valid(const AuditHead& head, const bundle::Ed25519PublicKey& key) {
    return signature_valid(audit_head_signed_bytes(head), head.signature, key);
}

std::string worker_result_signed_bytes(const WorkerResult& result) {
    json::Object o;
    o["format"] = std::string(kWorkerResultFormat);
    o["v"] = kStatementFormatVersion;
    o["request_seq"] = result.request_seq;
    o["motion_sha256"] = result.motion_sha256;
    o["from"] = result.from_style;
    o["from_version"] = result.from_version;
    o["to"] = result.to_style;
    o["to_version"] = result.to_version;
    o["output_sha256"] = result.output_sha256;
    o["output_bytes"] = result.output_bytes;
    return json::dump(o);
}

WorkerResult worker_result_of(const TransferReceipt& receipt) {
    return WorkerResult{receipt.request_seq,   receipt.motion_sha256, receipt.from_style,
                        receipt.from_version,  receipt.to_style,      receipt.to_version,
                        receipt.output_sha256, receipt.output_bytes};
}

Result<std::string> sign_worker_result(const WorkerResult& result,
                                       const bundle::Ed25519SecretKey& secret) {
    return sign_hex(worker_result_signed_bytes(result), secret);
}

bool worker_result_signature_valid(const WorkerResult& result, const std::string& signature_hex,
                                   const bundle::Ed25519PublicKey& key) {
    return signature_valid(worker_result_signed_bytes(result), signature_hex, key);
}

bool receipt_worker_signature_valid(const TransferReceipt& receipt) {
    if (receipt.worker.empty()) return true;
    Result<std::string> raw = util::from_hex(receipt.worker_key);
    if (!raw.ok() || raw->size() != 32) return false;
    bundle::Ed25519PublicKey key{};
    std::memcpy(key.data(), raw->data(), key.size());
    return worker_result_signature_valid(worker_result_of(receipt), receipt.worker_signature, key);
}

Status check_transfer_receipt(const TransferReceipt& receipt, const bundle::Ed25519PublicKey& key,
                              std::string_view motion_sent, std::string_view bvh_returned,
                              const TransferRequest& asked, const std::string& client) {
    auto mismatch = [](const std::string& what) {
        return Status::corrupt("the coordinator's transfer receipt " + what +
                               "; the output was not written (report this to the coordinator's "
                               "operator)");
    };
    if (receipt.coordinator_key != signing_key_hex(key)) {
        return mismatch("names another signing key than the one in --coordinator-key");
    }
    if (!transfer_receipt_signature_valid(receipt, key)) {
        return mismatch("is not signed by the key in --coordinator-key");
    }
    if (receipt.output_sha256 != util::sha256_hex(bvh_returned) ||
        receipt.output_bytes != static_cast<int64_t>(bvh_returned.size())) {
        return mismatch("does not match the motion returned (SHA-256 or length differ)");
    }
    if (receipt.motion_sha256 != util::sha256_hex(motion_sent)) {
        return mismatch("is for another motion than the one sent");
    }
    if (receipt.client != client || receipt.from_style != asked.from_style ||
        receipt.to_style != asked.to_style ||
        (asked.from_version != 0 && receipt.from_version != asked.from_version) ||
        (asked.to_version != 0 && receipt.to_version != asked.to_version)) {
        return mismatch("is for another client, style or version than asked");
    }
    if (asked.coordinator_only && !receipt.worker.empty()) {
        return mismatch("says worker '" + receipt.worker +
                        "' ran a transfer asked for the coordinator only");
    }
    if (!receipt_worker_signature_valid(receipt)) {
        return mismatch("names worker '" + receipt.worker +
                        "' but carries no valid signature of that worker over the result");
    }
    return {};
}

}  // namespace sb::net
