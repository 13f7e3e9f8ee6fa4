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

// What a client checks before it keeps a transfer's output: the receipt is signed by the pinned
// coordinator key, names that key, and its output digest and length are those of `bvh`; its
// request is `client`'s, for the styles asked and the motion sent, and no worker ran it when
// `asked` was coordinator-only. kCorrupt with the first mismatch otherwise.
Status check_transfer_receipt(const TransferReceipt& receipt, const bundle::Ed25519PublicKey& key,
                              std::string_view motion_sent, std::string_view bvh_returned,
                              const TransferRequest& asked, const std::string& client);

}  // namespace sb::net
