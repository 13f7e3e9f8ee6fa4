#include "common/net/uploader.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstring>

#include "common/net/statements.h"
#include "common/util/digest.h"

namespace sb::net {

namespace {

// The byte at `offset` of manifest || signature || weights, as a view of up to `max` bytes that
// does not cross a part boundary (the next call continues in the next part).
std::string_view stream_slice(std::string_view manifest, std::string_view signature,
                              std::string_view weights, uint64_t offset, size_t max) {
    for (std::string_view part : {manifest, signature, weights}) {
        if (offset < part.size()) return part.substr(offset, max);
        offset -= part.size();
    }
    return {};
}

}  // namespace

bool receipt_signature_valid(const ReceiptReply& receipt, const bundle::Ed25519PublicKey& key) {
    Result<std::string> raw = util::from_hex(receipt.signature);
    if (!raw.ok() || raw->size() != 64) return false;
    bundle::Ed25519Signature signature{};
    std::memcpy(signature.data(), raw->data(), signature.size());
    return bundle::ed25519_verify(key, receipt_signed_bytes(receipt), signature);
}

Result<UploadResult> upload_bundle(Client& client, const std::string& style,
                                   std::string_view manifest, std::string_view signature,
                                   std::string_view weights,
                                   const bundle::Ed25519PublicKey& coordinator_signing_key,
                                   const UploadOptions& options) {
    PublishBeginRequest begin;
    begin.style = style;
    begin.manifest_bytes = manifest.size();
    begin.signature_bytes = signature.size();
    begin.weights_bytes = weights.size();
    util::Sha256 hash;
    hash.update(manifest);
    hash.update(signature);
    hash.update(weights);
    begin.sha256 = util::to_hex(hash.finish());
    const uint64_t total = begin.total_bytes();

    UploadResult result;
    auto ask_where = [&]() -> Result<UploadReply> {
        SB_ASSIGN_OR_RETURN(ClientReply reply,
                            client.call(begin, {}, options.request_timeout, /*resend=*/true));
        auto* upload = std::get_if<UploadReply>(&reply.body);
        if (upload == nullptr || upload->total != total) {
            return Status::invalid_argument("coordinator answered publish-begin with " +
                                            std::string(reply_kind(reply.body)));
        }
        return *upload;
    };
    SB_ASSIGN_OR_RETURN(UploadReply state, ask_where());
    result.resumed_from = state.received;
    if (state.received > 0) {
        spdlog::info("resuming the upload at byte {} of {}", state.received, total);
    }
    if (options.progress) options.progress(state.received, total);
    size_t chunk = std::min<size_t>(options.chunk_bytes, static_cast<size_t>(state.chunk_bytes));
    uint64_t received = state.received;
    int restarts_without_progress = 0;
    while (received < total) {
        std::string_view bytes = stream_slice(manifest, signature, weights, received, chunk);
        Result<ClientReply> reply = client.call(PublishChunkRequest{state.upload, received}, bytes,
                                                options.request_timeout, /*resend=*/true);
        if (reply.ok()) {
            auto* upload = std::get_if<UploadReply>(&reply->body);
            if (upload == nullptr) {
                return Status::invalid_argument("coordinator answered publish-chunk with " +
                                                std::string(reply_kind(reply->body)));
            }
            if (upload->received > received) restarts_without_progress = 0;
            received = upload->received;
            if (options.progress) options.progress(received, total);
            continue;
        }
        // The coordinator restarted or lost bytes: ask it where to continue.
        StatusCode code = reply.status().code();
        if (code != StatusCode::kInvalidArgument && code != StatusCode::kNotFound) {
            return reply.status();
        }
        if (++restarts_without_progress > options.max_restarts) return reply.status();
        ++result.restarts;
        spdlog::warn("upload: {}; asking the coordinator where to continue",
                     reply.status().message());
        SB_ASSIGN_OR_RETURN(state, ask_where());
        received = state.received;
    }
    SB_ASSIGN_OR_RETURN(ClientReply reply, client.call(PublishCommitRequest{state.upload}, {},
                                                       options.commit_timeout, /*resend=*/false));
    auto* receipt = std::get_if<ReceiptReply>(&reply.body);
    if (receipt == nullptr) {
        return Status::invalid_argument("coordinator answered publish-commit with " +
                                        std::string(reply_kind(reply.body)));
    }
    if (!receipt_signature_valid(*receipt, coordinator_signing_key)) {
        return Status::permission_denied(
            "the coordinator's receipt is not signed by the key in --coordinator-key (" +
            receipt->style + "/" + std::to_string(receipt->version) +
            " may still be stored; "
            "check with the operator)");
    }
    result.receipt = *receipt;
    result.receipt.coordinator_key = signing_key_hex(coordinator_signing_key);
    return result;
}

}  // namespace sb::net
