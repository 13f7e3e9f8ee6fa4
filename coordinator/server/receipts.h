#pragma once

#include <string>
#include <string_view>

#include "common/audit/audit_log.h"
#include "common/crypto/ed25519.h"
#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/util/status.h"
#include "coordinator/store/registry.h"

// The statements `coordinator serve` signs for its peers (formats in common/net/protocol.h):
// a receipt for each transfer it answers and the current head of its audit log.
namespace sb::coord {

// Who ran a transfer: a transfer worker (its registered name and Ed25519 key), or nobody named
// (the coordinator's own threads).
struct TransferRunner {
    std::string worker;
    bundle::Ed25519PublicKey worker_key{};
    std::string worker_signature{};  // the worker's signature of the result (hex, 128)
};

// The signed receipt of a transfer: `client` sent `motion` (its request recorded as
// `request_seq`) and got `output`, whose reply record is `reply_record`; `runner` names the worker
// that ran it, if one did.
Result<net::TransferReceipt> make_transfer_receipt(
    const net::SecretIdentity& coordinator, const std::string& client, const RegistryEntry& from,
    const RegistryEntry& to, int64_t request_seq, std::string_view motion,
    const audit::Receipt& reply_record, std::string_view output, const TransferRunner& runner = {});

// The signed head: `record` is the last record of the log (that of the audit-head request).
Result<net::AuditHead> make_audit_head(const net::SecretIdentity& coordinator,
                                       const audit::Receipt& record);

}  // namespace sb::coord
