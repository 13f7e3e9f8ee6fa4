#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "common/util/bundle_limits.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "common/util/status.h"

// The StyleBridge wire protocol, all of it, between a peer (site or client, ZeroMQ DEALER) and
// the coordinator (ZeroMQ ROUTER, CURVE + ZAP allowlist; see common/net/transport.h).
//
// A message is one ZeroMQ multipart message of 1 or 2 frames (the ROUTER sees a routing-id
// frame first; it is not part of the protocol):
//   frame 0  header: a JSON object of at most kMaxHeaderBytes, parsed strictly (duplicate keys,
//            unknown fields, wrong types and out-of-range numbers are refused):
//              {"v": kProtocolVersion, "kind": "<kind>", "id": <uint, echoed in the reply>, ...}
//   frame 1  payload: raw bytes, at most kMaxPayloadBytes; present only for the kinds marked
//            [payload] below, and then required.
// The decoder checks the frame count and every size before it copies anything; network bytes
// never reach cereal or torch::load.
//
// Requests (peer -> coordinator)         | reply
//   ping                                  | pong {peer, role, server}
//   list-models                           | models {count} [payload: JSON array of ModelInfo]
//   publish-begin {style, manifest_bytes, | upload {upload, received, total, chunk_bytes}
//     signature_bytes, weights_bytes,     |   (also the way to resume: "received" is how many
//     sha256}                             |   bytes the coordinator already has)
//   publish-chunk {upload, offset}        | upload {...}
//     [payload: bytes at offset]          |
//   publish-commit {upload}               | receipt {style, version, site, manifest_sha256,
//                                         |   weights_sha256, audit_seq, audit_hash, time,
//                                         |   signature}
//   transfer {from, to, method, steps,    | transfer-result {from_version, to_version,
//     keyframes, alpha, seed,             |   audit_seq, [receipt]} [payload: BVH text]
//     [from_version, to_version,          |   (receipt: a TransferReceipt object, sent only
//      receipt: true,                     |   when the request asked for one, so clients
//      coordinator_only: true]}           |   older than receipts never see the field)
//     [payload: BVH text]                 |
//   audit-head                            | audit-head {head: an AuditHead object}
// Any request may instead get: error {code, message}.
//
// An upload is the byte stream manifest.json || manifest.sig || weights.safetensors, sent in
// chunks of at most kChunkBytes at increasing offsets; "sha256" is the SHA-256 of the whole
// stream. The coordinator stages it on disk and validates the bundle only at commit.
namespace sb::net {

constexpr int kProtocolVersion = 1;

// ---- limits (each one is checked before anything is allocated) -------------------------------
constexpr size_t kMaxFrames = 2;                     // header + optional payload
constexpr size_t kMaxHeaderBytes = 64u << 10;        // frame 0
constexpr size_t kChunkBytes = 4u << 20;             // largest publish-chunk payload
constexpr size_t kMaxPayloadBytes = 8u << 20;        // frame 1 (chunks, BVH in and out, listings)
constexpr size_t kMaxFrameBytes = kMaxPayloadBytes;  // the largest frame we accept
// ZMQ_MAXMSGSIZE on every socket. libzmq compares it with the frame as it arrives, which under
// CURVE is the encrypted MESSAGE command (plaintext + a few dozen bytes), so the socket gets a
// little slack and the decoder enforces kMaxFrameBytes exactly.
constexpr size_t kSocketMaxMessageSize = kMaxFrameBytes + 4096;
constexpr size_t kMaxMessageBytes = kMaxHeaderBytes + kMaxPayloadBytes;
// A bundle's parts (common/util/bundle_limits.h).
constexpr uint64_t kMaxManifestBytes = bundle_limits::kMaxManifestBytes;
constexpr uint64_t kSignatureBytes = bundle_limits::kSignatureBytes;
constexpr uint64_t kMaxWeightsBytes = bundle_limits::kMaxWeightsBytes;
using util::kMaxNameLength;  // style and site names (util/names.h)
constexpr size_t kMaxErrorMessage = 1024;

// The name rule and the rendering of peer-chosen strings (common/util/names.h).
using util::is_valid_name;
using util::quote_untrusted;
// `message` with control characters replaced by '?' and cut (on a UTF-8 boundary) to
// `max_length` bytes: what goes into error replies, logs and audit reasons.
std::string safe_message(std::string_view message, size_t max_length = kMaxErrorMessage);

// ---- requests --------------------------------------------------------------------------------
struct PingRequest {};
struct ListModelsRequest {};
struct PublishBeginRequest {
    std::string style;
    uint64_t manifest_bytes = 0;
    uint64_t signature_bytes = kSignatureBytes;
    uint64_t weights_bytes = 0;
    std::string sha256;  // of the whole stream, hex
    uint64_t total_bytes() const { return manifest_bytes + signature_bytes + weights_bytes; }
};
struct PublishChunkRequest {
    std::string upload;  // 32 hex digits, from the publish-begin reply
    uint64_t offset = 0;
};
struct PublishCommitRequest {
    std::string upload;
};
// The signed current head of the audit log; any registered peer may ask.
struct AuditHeadRequest {};
struct TransferRequest {
    std::string from_style;
    std::string to_style;
    std::string method = "kmcg";  // "vanilla" | "projection" | "kmcg"
    // Every option's range is util/transfer_limits.h's, as for the flags and
    // TransferOptions::validate.
    int64_t steps = 100;       // DDIM steps; = diffusion::TransferOptions{}.steps
    double keyframes = 5;      // per 150 frames
    double alpha = 0.1;        // KMCG step; = diffusion::TransferOptions{}.alpha
    int64_t seed = 0;          // >= 0
    int64_t from_version = 0;  // model version of each style; 0 (or absent) = the latest
    int64_t to_version = 0;
    // Optional on the wire (absent: the coordinator's defaults, diffusion::TransferOptions{}),
    // so a remote transfer takes every option a local one does; the coordinator checks them
    // with TransferOptions::validate.
    std::optional<int64_t> blend_frames;
    std::optional<double> keyframe_restyle;
    std::optional<double> content;  // KMCG's content weight
    std::optional<double> path_guidance;
    std::optional<int64_t> renoise_time;
    std::optional<int64_t> invert_time;
    // Ask for a signed TransferReceipt in the reply (optional on the wire, sent only when true).
    bool want_receipt = false;
    // Run it on the coordinator's own threads, never on a transfer worker (broker.h), which
    // would see the motion (optional on the wire, sent only when true).
    bool coordinator_only = false;
};

using RequestBody =
    std::variant<PingRequest, ListModelsRequest, PublishBeginRequest, PublishChunkRequest,
                 PublishCommitRequest, TransferRequest, AuditHeadRequest>;

struct Request {
    uint64_t id = 0;
    RequestBody body;
    std::string_view payload;  // frame 1; refers into the frames given to decode_request
};

std::string_view request_kind(const RequestBody& body);

// ---- replies ---------------------------------------------------------------------------------
struct PongReply {
    std::string peer;    // who the coordinator says we are (the ZAP User-Id)
    std::string role;    // "site" | "client"
    std::string server;  // "stylebridge-coordinator <version>"
};
struct ModelInfo {
    std::string style;
    int64_t version = 0;
    std::string site;
    std::string manifest_sha256;
    std::string weights_sha256;
    int64_t weights_bytes = 0;
    int64_t published_at = 0;  // ms since the Unix epoch, from the signed manifest
    // "style", "base" or "adapter"; a base's own content digest, or an adapter's base and its
    // digest (on the wire only for bases and adapters).
    std::string kind = "style";
    std::string base;
    std::string base_sha256;
};
struct ModelsReply {
    std::vector<ModelInfo> models;  // travels as the payload
};
struct UploadReply {
    std::string upload;
    uint64_t received = 0;  // bytes staged, contiguous from 0: the next chunk's offset
    uint64_t total = 0;
    uint64_t chunk_bytes = kChunkBytes;
};
// What the coordinator signs (Ed25519, its own key) and a site keeps.
struct ReceiptReply {
    std::string style;
    int64_t version = 0;
    std::string site;
    std::string manifest_sha256;
    std::string weights_sha256;
    int64_t audit_seq = 0;
    std::string audit_hash;
    std::string time;
    std::string signature;  // hex, over receipt_signed_bytes()
    // Hex (64) of the coordinator key the site checked `signature` with. Not on the wire and
    // not signed (sites older than this field verify the same signed bytes): the site adds it
    // when it keeps the receipt, so `audit verify --expect` tells another coordinator's receipt
    // from a forged one, as with transfer receipts. Empty in receipts kept before it existed.
    std::string coordinator_key{};
};
// ---- signed statements a peer keeps (receipts and heads) -----------------------------------
// Each is a JSON object that travels inside a reply header and is saved to a file as is:
// {"format": "...", "v": kStatementFormatVersion, <fields>, "signature": hex}. The coordinator
// signs (Ed25519, its own key) the canonical JSON (json::dump) of the object without
// "signature"; "coordinator_key" names that key (hex), so a statement from another coordinator
// is told apart from a forged one. `coordinator audit verify --expect FILE` checks one against
// the log: the record at audit_seq must exist with audit_hash (and, for a transfer, the same
// client and output digest).
constexpr int kStatementFormatVersion = 1;
constexpr const char* kTransferReceiptFormat = "stylebridge-transfer-receipt";
constexpr const char* kAuditHeadFormat = "stylebridge-audit-head";
constexpr size_t kMaxStatementBytes = 4u << 10;  // a statement file or header object

// A transfer the coordinator answered: what was asked (client, styles and versions, the record
// of the request and the SHA-256 of the BVH sent), who ran it (a transfer worker, by name and
// Ed25519 key, or the coordinator itself) and what it returned (the record of the reply, its
// hash, and the SHA-256 and length of the BVH returned).
struct TransferReceipt {
    std::string coordinator_key;  // hex (64), the Ed25519 public key that signed
    std::string client;           // the client's registered name
    std::string from_style;
    int64_t from_version = 0;
    std::string to_style;
    int64_t to_version = 0;
    int64_t request_seq = 0;    // the audit record of the request
    std::string motion_sha256;  // SHA-256 of the BVH bytes sent
    int64_t audit_seq = 0;      // the audit record of the reply ("transfer-reply", "sent")
    std::string audit_hash;     // that record's hash
    std::string time;           // that record's time (UTC)
    std::string output_sha256;  // SHA-256 of the BVH bytes returned
    int64_t output_bytes = 0;
    // The transfer worker that ran it: its registered name and Ed25519 key (hex, 64), and the
    // worker's own signature (hex, 128) over its result (statements.h, worker_result_signed_bytes:
    // the request's record and motion digest, the styles and versions, the output's digest and
    // length), which the coordinator checked before it accepted the result. All three empty (and
    // absent from the JSON, so the signed bytes are those of receipts older than the fields) when
    // the coordinator's own threads ran it.
    std::string worker;
    std::string worker_key;
    std::string worker_signature;
    std::string signature;  // hex (128)
};

// The audit log's last record when the coordinator answered (the record of that audit-head
// request itself, so the head covers everything before it).
struct AuditHead {
    std::string coordinator_key;  // hex (64)
    int64_t seq = 0;
    std::string hash;
    std::string time;
    std::string signature;  // hex (128)
};

json::Object transfer_receipt_to_json(const TransferReceipt& receipt);  // with "signature"
Result<TransferReceipt> transfer_receipt_from_json(const json::Value& value);
std::string transfer_receipt_signed_bytes(const TransferReceipt& receipt);
json::Object audit_head_to_json(const AuditHead& head);
Result<AuditHead> audit_head_from_json(const json::Value& value);
std::string audit_head_signed_bytes(const AuditHead& head);
// A publish receipt as `site_trainer publish --json` prints it: the receipt's fields, its
// "signature" and "coordinator_key" (when known), plus the publisher's own "bytes",
// "resumed_from" and "seconds" (not signed, ignored when read).
json::Object publish_receipt_to_json(const ReceiptReply& receipt);
Result<ReceiptReply> publish_receipt_from_json(const json::Value& value);
// Parses a saved statement (at most kMaxStatementBytes of JSON) into an object.
Result<json::Object> parse_statement(std::string_view text);

struct TransferReply {
    int64_t from_version = 0;
    int64_t to_version = 0;
    int64_t audit_seq = 0;                     // the record of the request
    std::optional<TransferReceipt> receipt{};  // when the request asked for one
    // the BVH travels as the payload
};
struct AuditHeadReply {
    AuditHead head;
};
struct ErrorReply {
    std::string code;  // "invalid" | "refused" | "not-found" | "busy" | "unsupported" | "internal"
    std::string message;
};

using ReplyBody = std::variant<PongReply, ModelsReply, UploadReply, ReceiptReply, TransferReply,
                               AuditHeadReply, ErrorReply>;

struct Reply {
    uint64_t id = 0;
    ReplyBody body;
    std::string_view payload;  // frame 1 (the BVH of a transfer-result)
};

std::string_view reply_kind(const ReplyBody& body);

// ---- encoding and decoding -------------------------------------------------------------------
// Frames of a request or reply, in order. The payload is copied into the last frame.
std::vector<std::string> encode_request(const Request& request);
std::vector<std::string> encode_reply(const Reply& reply);

// Strict decoders of bytes from the network: every failure is kInvalidArgument with a message
// safe to log and to send back (bounded, no raw peer bytes). `frames` excludes the routing id.
Result<Request> decode_request(std::span<const std::string_view> frames);
Result<Reply> decode_reply(std::span<const std::string_view> frames);

// The id of a request header even when the rest is malformed (0 when there is none), so an
// error reply can still be matched by the peer.
uint64_t peek_request_id(std::string_view header);

// The bytes the coordinator signs in a receipt: canonical JSON of every field but "signature".
std::string receipt_signed_bytes(const ReceiptReply& receipt);

// Error code <-> Status, so callers see a coordinator's refusal as an ordinary Status.
std::string error_code_for(const Status& status);
Status status_from_error(const ErrorReply& error);

json::Value model_info_to_json(const ModelInfo& info);
Result<ModelInfo> model_info_from_json(const json::Value& value);

}  // namespace sb::net
