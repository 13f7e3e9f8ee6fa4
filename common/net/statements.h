#pragma once

#include <string>
#include <string_view>

#include "common/crypto/ed25519.h"
#include "common/net/protocol.h"
#include "common/util/status.h"

// Signing and checking the coordinator's signed statements (common/net/protocol.h: the publish
// receipt, the transfer receipt, the audit head). The coordinator signs with its Ed25519 key;
// a peer or an auditor checks with the public key it pinned (coordinator.pub).
namespace sb::net {

// The hex form of a public key, as statements name their signer in "coordinator_key".
std::string signing_key_hex(const bundle::Ed25519PublicKey& key);

// Fills `signature` (hex) over the statement's signed bytes. Fails only if OpenSSL does.
Status sign_transfer_receipt(TransferReceipt& receipt, const bundle::Ed25519SecretKey& secret);
Status sign_audit_head(AuditHead& head, const bundle::Ed25519SecretKey& secret);

// Whether each carries a valid signature by `key` over exactly its fields.
bool transfer_receipt_signature_valid(const TransferReceipt& receipt,
                                      const bundle::Ed25519PublicKey& key);
bool audit_head_signature_valid(const AuditHead& head, const bundle::Ed25519PublicKey& key);

// What a transfer worker signs (Ed25519, its own registered key) over each result it returns,
// so that neither the coordinator nor anyone on the way can pass other bytes off as its work:
// the canonical JSON of {"format": kWorkerResultFormat, "v", every field below}. The coordinator
// checks it before it accepts the result, and the transfer receipt carries it (TransferReceipt::
// worker_signature), so a client or auditor can check it from the receipt alone.
constexpr const char* kWorkerResultFormat = "stylebridge-worker-result";
struct WorkerResult {
    int64_t request_seq = 0;    // the job: the audit record of its transfer request
    std::string motion_sha256;  // SHA-256 of the BVH the job carried (the request's payload)
    std::string from_style;
    int64_t from_version = 0;
    std::string to_style;
    int64_t to_version = 0;
    std::string output_sha256;  // SHA-256 of the BVH returned
    int64_t output_bytes = 0;
};
std::string worker_result_signed_bytes(const WorkerResult& result);
// The result a receipt describes (its request, styles, versions and output).
WorkerResult worker_result_of(const TransferReceipt& receipt);
// The signature (hex, 128) of `result` by `secret`. Fails only if OpenSSL does.
Result<std::string> sign_worker_result(const WorkerResult& result,
                                       const bundle::Ed25519SecretKey& secret);
bool worker_result_signature_valid(const WorkerResult& result, const std::string& signature_hex,
                                   const bundle::Ed25519PublicKey& key);
// For a receipt that names a worker: its worker_key is well formed and its worker_signature
// verifies with it over the result the receipt describes. True for a receipt naming none.
bool receipt_worker_signature_valid(const TransferReceipt& receipt);

// What a client checks before it keeps a transfer's output: the receipt is signed by the pinned
// coordinator key, names that key, and its output digest and length are those of `bvh`; its
// request is `client`'s, for the styles asked and the motion sent, no worker ran it when `asked`
// was coordinator-only, and a worker it names signed the result (receipt_worker_signature_valid).
// kCorrupt with the first mismatch otherwise.
Status check_transfer_receipt(const TransferReceipt& receipt, const bundle::Ed25519PublicKey& key,
                              std::string_view motion_sent, std::string_view bvh_returned,
                              const TransferRequest& asked, const std::string& client);

}  // namespace sb::net
