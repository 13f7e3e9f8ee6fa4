#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>

#include "common/crypto/ed25519.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/util/status.h"

// The site's side of a chunked, resumable upload (protocol.h: publish-begin/-chunk/-commit).
namespace sb::net {

struct UploadOptions {
    std::chrono::milliseconds request_timeout{60000};  // per begin/chunk, reconnects included
    std::chrono::milliseconds commit_timeout{300000};  // the coordinator validates the bundle
    size_t chunk_bytes = kChunkBytes;                  // at most the coordinator's chunk size
    int max_restarts = 8;  // publish-begin again after this many refused chunks without progress
    // Bytes the coordinator holds of the total: once after publish-begin (where the upload
    // starts or resumes), then after every acknowledged chunk.
    std::function<void(uint64_t received, uint64_t total)> progress;
};

struct UploadResult {
    ReceiptReply receipt;
    uint64_t resumed_from = 0;  // bytes the coordinator already had at the first begin
    int restarts = 0;           // times the upload asked publish-begin where to continue
};

// Uploads manifest || signature || weights and commits. A dropped connection or a restarted
// coordinator is survived: chunks are resent after reconnecting, and publish-begin (idempotent)
// says where the coordinator's staged bytes end. The receipt's signature is checked against
// `coordinator_signing_key`, which the result's receipt names (ReceiptReply::coordinator_key).
Result<UploadResult> upload_bundle(Client& client, const std::string& style,
                                   std::string_view manifest, std::string_view signature,
                                   std::string_view weights,
                                   const bundle::Ed25519PublicKey& coordinator_signing_key,
                                   const UploadOptions& options = {});

// Whether `receipt` carries a valid signature by the coordinator's Ed25519 key.
bool receipt_signature_valid(const ReceiptReply& receipt, const bundle::Ed25519PublicKey& key);

}  // namespace sb::net
