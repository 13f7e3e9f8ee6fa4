#include "coordinator/server/receipts.h"

#include "common/net/statements.h"
#include "common/util/digest.h"

namespace sb::coord {

Result<net::TransferReceipt> make_transfer_receipt(
    const net::SecretIdentity& coordinator, const std::string& client, const RegistryEntry& from,
    const RegistryEntry& to, int64_t request_seq, std::string_view motion,
    const audit::Receipt& reply_record, std::string_view output, const TransferRunner& runner) {
    net::TransferReceipt receipt;
    receipt.coordinator_key = net::signing_key_hex(coordinator.public_identity.signing_key);
    receipt.client = client;
    receipt.from_style = from.style;
    receipt.from_version = from.version;
    receipt.to_style = to.style;
    receipt.to_version = to.version;
    receipt.request_seq = request_seq;
    receipt.motion_sha256 = util::sha256_hex(motion);
    receipt.audit_seq = reply_record.seq;
    receipt.audit_hash = reply_record.hash;
    receipt.time = reply_record.time;
    receipt.output_sha256 = util::sha256_hex(output);
    receipt.output_bytes = static_cast<int64_t>(output.size());
    if (!runner.worker.empty()) {
        receipt.worker = runner.worker;
        receipt.worker_key = net::signing_key_hex(runner.worker_key);
        receipt.worker_signature = runner.worker_signature;
    }
    SB_RETURN_IF_ERROR(net::sign_transfer_receipt(receipt, coordinator.signing_secret));
    return receipt;
}

Result<net::AuditHead> make_audit_head(const net::SecretIdentity& coordinator,
                                       const audit::Receipt& record) {
    net::AuditHead head;
    head.coordinator_key = net::signing_key_hex(coordinator.public_identity.signing_key);
    head.seq = record.seq;
    head.hash = record.hash;
    head.time = record.time;
    SB_RETURN_IF_ERROR(net::sign_audit_head(head, coordinator.signing_secret));
    return head;
}

}  // namespace sb::coord
