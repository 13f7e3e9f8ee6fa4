#include "common/net/protocol.h"

#include <cmath>

#include "common/util/transfer_limits.h"
#include "common/util/utf8.h"

namespace sb::net {

namespace {

template <class... Ts>
struct Overloaded : Ts... {
    using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

Status invalid(std::string message) { return Status::invalid_argument(std::move(message)); }

// A transfer option's field, within its range (util/transfer_limits.h).
Result<int64_t> get_option(const json::Object& h, const transfer_limits::IntRange& range) {
    return json::get_int(h, range.field, range.min, range.max);
}
Result<double> get_option(const json::Object& h, const transfer_limits::RealRange& range) {
    SB_ASSIGN_OR_RETURN(const double value, json::get_double(h, range.field));
    if (!range.contains(value)) {
        std::string message = "field '";
        message += range.field;
        message += "' must be in ";
        message += range.text();
        return invalid(std::move(message));
    }
    return value;
}

bool is_hex(std::string_view text, size_t length) {
    if (text.size() != length) return false;
    for (char c : text) {
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    }
    return true;
}

Result<json::Object> parse_header(std::string_view header) {
    if (header.size() > kMaxHeaderBytes) {
        return invalid("header of " + std::to_string(header.size()) +
                       " bytes exceeds the limit of " + std::to_string(kMaxHeaderBytes));
    }
    json::ParseOptions options;
    options.max_bytes = kMaxHeaderBytes;
    options.max_depth = 4;
    options.max_members = 4096;
    Result<json::Value> value = json::parse(header, options);
    if (!value.ok()) return invalid("header is not valid JSON: " + value.status().message());
    if (!value->is_object()) return invalid("header must be a JSON object");
    return std::move(value->as_object());
}

// Checks "v" and "kind", returns the kind and the id.
struct Envelope {
    std::string kind;
    uint64_t id = 0;
};

Result<Envelope> parse_envelope(const json::Object& header) {
    Result<int64_t> version = json::get_int(header, "v", 0, INT32_MAX);
    if (!version.ok()) return invalid("header: " + version.status().message());
    if (*version != kProtocolVersion) {
        return Status(StatusCode::kInvalidArgument,
                      "protocol version " + std::to_string(*version) +
                          " is not supported (this side speaks version " +
                          std::to_string(kProtocolVersion) + "; upgrade the older side)");
    }
    Envelope envelope;
    SB_ASSIGN_OR_RETURN(envelope.kind, json::get_string(header, "kind", 32));
    SB_ASSIGN_OR_RETURN(int64_t id, json::get_int(header, "id", 0, INT64_MAX));
    envelope.id = static_cast<uint64_t>(id);
    return envelope;
}

Result<std::string> get_name(const json::Object& header, std::string_view key) {
    SB_ASSIGN_OR_RETURN(std::string name, json::get_string(header, key, kMaxNameLength));
    SB_RETURN_IF_ERROR(util::check_name(name, "field '" + std::string(key) + "'"));
    return name;
}

Result<std::string> get_hex(const json::Object& header, std::string_view key, size_t length) {
    SB_ASSIGN_OR_RETURN(std::string text, json::get_string(header, key, length));
    if (!is_hex(text, length)) {
        return invalid("field '" + std::string(key) + "' must be " + std::to_string(length) +
                       " lower-case hex digits");
    }
    return text;
}

Result<uint64_t> get_u64(const json::Object& header, std::string_view key, uint64_t min,
                         uint64_t max) {
    SB_ASSIGN_OR_RETURN(int64_t value, json::get_int(header, key, static_cast<int64_t>(min),
                                                     static_cast<int64_t>(max)));
    return static_cast<uint64_t>(value);
}

Status check_payload(std::span<const std::string_view> frames, bool wanted, std::string_view kind) {
    if (wanted && frames.size() != 2) {
        return invalid(std::string(kind) + " needs a payload frame");
    }
    if (!wanted && frames.size() != 1) {
        return invalid(std::string(kind) + " takes no payload frame");
    }
    return {};
}

Status check_frames(std::span<const std::string_view> frames) {
    if (frames.empty()) return invalid("empty message");
    if (frames.size() > kMaxFrames) {
        return invalid("message of " + std::to_string(frames.size()) + " frames; at most " +
                       std::to_string(kMaxFrames) + " are allowed");
    }
    if (frames.size() == 2 && frames[1].size() > kMaxPayloadBytes) {
        return invalid("payload of " + std::to_string(frames[1].size()) +
                       " bytes exceeds the limit of " + std::to_string(kMaxPayloadBytes));
    }
    return {};
}

json::Object envelope_object(std::string_view kind, uint64_t id) {
    json::Object header;
    header["v"] = kProtocolVersion;
    header["kind"] = std::string(kind);
    header["id"] = static_cast<int64_t>(id);
    return header;
}

json::Object receipt_object(const ReceiptReply& r) {
    json::Object o;
    o["style"] = r.style;
    o["version"] = r.version;
    o["site"] = r.site;
    o["manifest_sha256"] = r.manifest_sha256;
    o["weights_sha256"] = r.weights_sha256;
    o["audit_seq"] = r.audit_seq;
    o["audit_hash"] = r.audit_hash;
    o["time"] = r.time;
    return o;
}

Result<ReceiptReply> receipt_fields(const json::Object& h) {
    ReceiptReply r;
    SB_ASSIGN_OR_RETURN(r.style, get_name(h, "style"));
    SB_ASSIGN_OR_RETURN(r.version, json::get_int(h, "version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(r.site, get_name(h, "site"));
    SB_ASSIGN_OR_RETURN(r.manifest_sha256, get_hex(h, "manifest_sha256", 64));
    SB_ASSIGN_OR_RETURN(r.weights_sha256, get_hex(h, "weights_sha256", 64));
    SB_ASSIGN_OR_RETURN(r.audit_seq, json::get_int(h, "audit_seq", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(r.audit_hash, get_hex(h, "audit_hash", 64));
    SB_ASSIGN_OR_RETURN(r.time, json::get_string(h, "time", 32));
    SB_ASSIGN_OR_RETURN(r.signature, get_hex(h, "signature", 128));
    return r;
}

Result<RequestBody> decode_request_body(const Envelope& envelope, const json::Object& h,
                                        std::span<const std::string_view> frames) {
    const std::string& kind = envelope.kind;
    if (kind == "ping" || kind == "list-models" || kind == "audit-head") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        if (kind == "ping") return RequestBody(PingRequest{});
        if (kind == "audit-head") return RequestBody(AuditHeadRequest{});
        return RequestBody(ListModelsRequest{});
    }
    if (kind == "publish-begin") {
        SB_RETURN_IF_ERROR(json::only_keys(h,
                                           {"v", "kind", "id", "style", "manifest_bytes",
                                            "signature_bytes", "weights_bytes", "sha256"},
                                           kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        PublishBeginRequest r;
        SB_ASSIGN_OR_RETURN(r.style, get_name(h, "style"));
        SB_ASSIGN_OR_RETURN(r.manifest_bytes, get_u64(h, "manifest_bytes", 2, kMaxManifestBytes));
        SB_ASSIGN_OR_RETURN(r.signature_bytes,
                            get_u64(h, "signature_bytes", kSignatureBytes, kSignatureBytes));
        SB_ASSIGN_OR_RETURN(r.weights_bytes, get_u64(h, "weights_bytes", 8, kMaxWeightsBytes));
        SB_ASSIGN_OR_RETURN(r.sha256, get_hex(h, "sha256", 64));
        return RequestBody(std::move(r));
    }
    if (kind == "publish-chunk") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "upload", "offset"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, true, kind));
        if (frames[1].empty() || frames[1].size() > kChunkBytes) {
            return invalid("chunk of " + std::to_string(frames[1].size()) +
                           " bytes; chunks hold 1 to " + std::to_string(kChunkBytes) + " bytes");
        }
        PublishChunkRequest r;
        SB_ASSIGN_OR_RETURN(r.upload, get_hex(h, "upload", 32));
        SB_ASSIGN_OR_RETURN(
            r.offset,
            get_u64(h, "offset", 0, kMaxManifestBytes + kSignatureBytes + kMaxWeightsBytes));
        return RequestBody(std::move(r));
    }
    if (kind == "publish-commit") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "upload"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        PublishCommitRequest r;
        SB_ASSIGN_OR_RETURN(r.upload, get_hex(h, "upload", 32));
        return RequestBody(std::move(r));
    }
    if (kind == "transfer") {
        SB_RETURN_IF_ERROR(json::only_keys(h,
                                           {"v",
                                            "kind",
                                            "id",
                                            "from",
                                            "to",
                                            "method",
                                            "steps",
                                            "keyframes",
                                            "alpha",
                                            "seed",
                                            "from_version",
                                            "to_version",
                                            "blend_frames",
                                            "keyframe_restyle",
                                            "content",
                                            "renoise_time",
                                            "invert_time",
                                            "path_guidance",
                                            "receipt",
                                            "coordinator_only"},
                                           kind));
        SB_RETURN_IF_ERROR(check_payload(frames, true, kind));
        if (frames[1].empty()) return invalid("transfer needs a BVH motion as its payload");
        TransferRequest r;
        SB_ASSIGN_OR_RETURN(r.from_style, get_name(h, "from"));
        SB_ASSIGN_OR_RETURN(r.to_style, get_name(h, "to"));
        SB_ASSIGN_OR_RETURN(r.method, json::get_string(h, "method", 16));
        if (r.method != "vanilla" && r.method != "projection" && r.method != "kmcg") {
            return invalid("field 'method' must be \"vanilla\", \"projection\" or \"kmcg\", got " +
                           quote_untrusted(r.method));
        }
        namespace limits = transfer_limits;
        SB_ASSIGN_OR_RETURN(r.steps, get_option(h, limits::kSteps));
        SB_ASSIGN_OR_RETURN(r.keyframes, get_option(h, limits::kKeyframes));
        SB_ASSIGN_OR_RETURN(r.alpha, get_option(h, limits::kAlpha));
        SB_ASSIGN_OR_RETURN(r.seed, get_option(h, limits::kSeed));
        // Optional: absent means the latest version.
        for (auto [key, out] : {std::make_pair("from_version", &r.from_version),
                                std::make_pair("to_version", &r.to_version)}) {
            if (h.contains(key)) {
                SB_ASSIGN_OR_RETURN(*out, json::get_int(h, key, 1, INT64_MAX));
            }
        }
        // Optional: absent means the coordinator's default.
        auto optional = [&h](auto& out, const auto& range) -> Status {
            if (!h.contains(range.field)) return {};
            SB_ASSIGN_OR_RETURN(out, get_option(h, range));
            return {};
        };
        SB_RETURN_IF_ERROR(optional(r.blend_frames, limits::kBlendFrames));
        SB_RETURN_IF_ERROR(optional(r.keyframe_restyle, limits::kKeyframeRestyle));
        SB_RETURN_IF_ERROR(optional(r.content, limits::kContent));
        SB_RETURN_IF_ERROR(optional(r.renoise_time, limits::kRenoiseTime));
        SB_RETURN_IF_ERROR(optional(r.invert_time, limits::kInvertTime));
        SB_RETURN_IF_ERROR(optional(r.path_guidance, limits::kPathGuidance));
        if (h.contains("receipt")) {
            SB_ASSIGN_OR_RETURN(r.want_receipt, json::get_bool(h, "receipt"));
        }
        if (h.contains("coordinator_only")) {
            SB_ASSIGN_OR_RETURN(r.coordinator_only, json::get_bool(h, "coordinator_only"));
        }
        return RequestBody(std::move(r));
    }
    return invalid("unknown request kind " + quote_untrusted(kind));
}

Result<ReplyBody> decode_reply_body(const Envelope& envelope, const json::Object& h,
                                    std::span<const std::string_view> frames) {
    const std::string& kind = envelope.kind;
    if (kind == "pong") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "peer", "role", "server"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        PongReply r;
        SB_ASSIGN_OR_RETURN(r.peer, get_name(h, "peer"));
        SB_ASSIGN_OR_RETURN(r.role, json::get_string(h, "role", 16));
        SB_ASSIGN_OR_RETURN(r.server, json::get_string(h, "server", 128));
        return ReplyBody(std::move(r));
    }
    if (kind == "models") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "count"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, true, kind));
        SB_ASSIGN_OR_RETURN(int64_t count, json::get_int(h, "count", 0, 1 << 20));
        json::ParseOptions options;
        options.max_bytes = kMaxPayloadBytes;
        options.max_depth = 4;
        Result<json::Value> list = json::parse(frames[1], options);
        if (!list.ok()) return invalid("models payload: " + list.status().message());
        if (!list->is_array()) return invalid("models payload must be a JSON array");
        if (static_cast<int64_t>(list->as_array().size()) != count) {
            return invalid("models payload holds " + std::to_string(list->as_array().size()) +
                           " entries, the header says " + std::to_string(count));
        }
        ModelsReply r;
        for (const json::Value& item : list->as_array()) {
            SB_ASSIGN_OR_RETURN(ModelInfo info, model_info_from_json(item));
            r.models.push_back(std::move(info));
        }
        return ReplyBody(std::move(r));
    }
    if (kind == "upload") {
        SB_RETURN_IF_ERROR(json::only_keys(
            h, {"v", "kind", "id", "upload", "received", "total", "chunk_bytes"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        UploadReply r;
        uint64_t max_total = kMaxManifestBytes + kSignatureBytes + kMaxWeightsBytes;
        SB_ASSIGN_OR_RETURN(r.upload, get_hex(h, "upload", 32));
        SB_ASSIGN_OR_RETURN(r.total, get_u64(h, "total", 0, max_total));
        SB_ASSIGN_OR_RETURN(r.received, get_u64(h, "received", 0, r.total));
        SB_ASSIGN_OR_RETURN(r.chunk_bytes, get_u64(h, "chunk_bytes", 1, kChunkBytes));
        return ReplyBody(std::move(r));
    }
    if (kind == "receipt") {
        SB_RETURN_IF_ERROR(
            json::only_keys(h,
                            {"v", "kind", "id", "style", "version", "site", "manifest_sha256",
                             "weights_sha256", "audit_seq", "audit_hash", "time", "signature"},
                            kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        SB_ASSIGN_OR_RETURN(ReceiptReply r, receipt_fields(h));
        return ReplyBody(std::move(r));
    }
    if (kind == "transfer-result") {
        SB_RETURN_IF_ERROR(json::only_keys(
            h, {"v", "kind", "id", "from_version", "to_version", "audit_seq", "receipt"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, true, kind));
        TransferReply r;
        SB_ASSIGN_OR_RETURN(r.from_version, json::get_int(h, "from_version", 1, INT64_MAX));
        SB_ASSIGN_OR_RETURN(r.to_version, json::get_int(h, "to_version", 1, INT64_MAX));
        SB_ASSIGN_OR_RETURN(r.audit_seq, json::get_int(h, "audit_seq", 1, INT64_MAX));
        if (h.contains("receipt")) {
            Result<TransferReceipt> receipt = transfer_receipt_from_json(h.at("receipt"));
            if (!receipt.ok()) return invalid("transfer-result: " + receipt.status().message());
            r.receipt = std::move(*receipt);
        }
        return ReplyBody(std::move(r));
    }
    if (kind == "audit-head") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "head"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        SB_RETURN_IF_ERROR(json::member(h, "head").status());
        Result<AuditHead> head = audit_head_from_json(h.at("head"));
        if (!head.ok()) return invalid("audit-head: " + head.status().message());
        return ReplyBody(AuditHeadReply{std::move(*head)});
    }
    if (kind == "error") {
        SB_RETURN_IF_ERROR(json::only_keys(h, {"v", "kind", "id", "code", "message"}, kind));
        SB_RETURN_IF_ERROR(check_payload(frames, false, kind));
        ErrorReply r;
        SB_ASSIGN_OR_RETURN(r.code, json::get_string(h, "code", 32));
        SB_ASSIGN_OR_RETURN(r.message, json::get_string(h, "message", kMaxErrorMessage));
        return ReplyBody(std::move(r));
    }
    return invalid("unknown reply kind " + quote_untrusted(kind));
}

}  // namespace

// Also replaces bytes that are not well-formed UTF-8 with '?', so its output is valid UTF-8.
std::string safe_message(std::string_view message, size_t max_length) {
    std::string out;
    size_t end = std::min(message.size(), max_length);
    while (end > 0 && end < message.size() &&
           (static_cast<unsigned char>(message[end]) & 0xC0) == 0x80) {
        --end;
    }
    out.reserve(end + 3);
    for (size_t i = 0; i < end;) {
        unsigned char u = static_cast<unsigned char>(message[i]);
        size_t n = util::utf8_sequence_length(message.substr(0, end), i);
        if (n == 0 || u < 0x20 || u == 0x7f) {
            out += '?';
            ++i;
        } else {
            out.append(message.substr(i, n));
            i += n;
        }
    }
    if (end < message.size()) out += "...";
    return out;
}

std::string_view request_kind(const RequestBody& body) {
    return std::visit(
        Overloaded{
            [](const PingRequest&) { return std::string_view("ping"); },
            [](const ListModelsRequest&) { return std::string_view("list-models"); },
            [](const PublishBeginRequest&) { return std::string_view("publish-begin"); },
            [](const PublishChunkRequest&) { return std::string_view("publish-chunk"); },
            [](const PublishCommitRequest&) { return std::string_view("publish-commit"); },
            [](const TransferRequest&) { return std::string_view("transfer"); },
            [](const AuditHeadRequest&) { return std::string_view("audit-head"); },
        },
        body);
}

std::string_view reply_kind(const ReplyBody& body) {
    return std::visit(Overloaded{
                          [](const PongReply&) { return std::string_view("pong"); },
                          [](const ModelsReply&) { return std::string_view("models"); },
                          [](const UploadReply&) { return std::string_view("upload"); },
                          [](const ReceiptReply&) { return std::string_view("receipt"); },
                          [](const TransferReply&) { return std::string_view("transfer-result"); },
                          [](const AuditHeadReply&) { return std::string_view("audit-head"); },
                          [](const ErrorReply&) { return std::string_view("error"); },
                      },
                      body);
}

std::vector<std::string> encode_request(const Request& request) {
    json::Object h = envelope_object(request_kind(request.body), request.id);
    bool payload = false;
    std::visit(Overloaded{
                   [](const PingRequest&) {},
                   [](const ListModelsRequest&) {},
                   [](const AuditHeadRequest&) {},
                   [&](const PublishBeginRequest& r) {
                       h["style"] = r.style;
                       h["manifest_bytes"] = static_cast<int64_t>(r.manifest_bytes);
                       h["signature_bytes"] = static_cast<int64_t>(r.signature_bytes);
                       h["weights_bytes"] = static_cast<int64_t>(r.weights_bytes);
                       h["sha256"] = r.sha256;
                   },
                   [&](const PublishChunkRequest& r) {
                       h["upload"] = r.upload;
                       h["offset"] = static_cast<int64_t>(r.offset);
                       payload = true;
                   },
                   [&](const PublishCommitRequest& r) { h["upload"] = r.upload; },
                   [&](const TransferRequest& r) {
                       h["from"] = r.from_style;
                       h["to"] = r.to_style;
                       h["method"] = r.method;
                       h["steps"] = r.steps;
                       h["keyframes"] = r.keyframes;
                       h["alpha"] = r.alpha;
                       h["seed"] = r.seed;
                       if (r.from_version != 0) h["from_version"] = r.from_version;
                       if (r.to_version != 0) h["to_version"] = r.to_version;
                       if (r.blend_frames) h["blend_frames"] = *r.blend_frames;
                       if (r.keyframe_restyle) h["keyframe_restyle"] = *r.keyframe_restyle;
                       if (r.content) h["content"] = *r.content;
                       if (r.path_guidance) h["path_guidance"] = *r.path_guidance;
                       if (r.renoise_time) h["renoise_time"] = *r.renoise_time;
                       if (r.invert_time) h["invert_time"] = *r.invert_time;
                       if (r.want_receipt) h["receipt"] = true;
                       if (r.coordinator_only) h["coordinator_only"] = true;
                       payload = true;
                   },
               },
               request.body);
    std::vector<std::string> frames{json::dump(h)};
    if (payload) frames.emplace_back(request.payload);
    return frames;
}

std::vector<std::string> encode_reply(const Reply& reply) {
    json::Object h = envelope_object(reply_kind(reply.body), reply.id);
    std::optional<std::string> payload;
    std::visit(Overloaded{
                   [&](const PongReply& r) {
                       h["peer"] = r.peer;
                       h["role"] = r.role;
                       h["server"] = r.server;
                   },
                   [&](const ModelsReply& r) {
                       json::Array list;
                       for (const ModelInfo& info : r.models)
                           list.push_back(model_info_to_json(info));
                       h["count"] = static_cast<int64_t>(list.size());
                       payload = json::dump(json::Value(std::move(list)));
                   },
                   [&](const UploadReply& r) {
                       h["upload"] = r.upload;
                       h["received"] = static_cast<int64_t>(r.received);
                       h["total"] = static_cast<int64_t>(r.total);
                       h["chunk_bytes"] = static_cast<int64_t>(r.chunk_bytes);
                   },
                   [&](const ReceiptReply& r) {
                       for (auto& [key, value] : receipt_object(r)) h[key] = value;
                       h["signature"] = r.signature;
                   },
                   [&](const TransferReply& r) {
                       h["from_version"] = r.from_version;
                       h["to_version"] = r.to_version;
                       h["audit_seq"] = r.audit_seq;
                       if (r.receipt) h["receipt"] = transfer_receipt_to_json(*r.receipt);
                       payload = std::string(reply.payload);
                   },
                   [&](const AuditHeadReply& r) { h["head"] = audit_head_to_json(r.head); },
                   [&](const ErrorReply& r) {
                       h["code"] = r.code;
                       h["message"] = safe_message(r.message);
                   },
               },
               reply.body);
    std::vector<std::string> frames{json::dump(h)};
    if (payload) frames.push_back(std::move(*payload));
    return frames;
}

Result<Request> decode_request(std::span<const std::string_view> frames) {
    SB_RETURN_IF_ERROR(check_frames(frames));
    SB_ASSIGN_OR_RETURN(json::Object header, parse_header(frames[0]));
    SB_ASSIGN_OR_RETURN(Envelope envelope, parse_envelope(header));
    Request request;
    request.id = envelope.id;
    SB_ASSIGN_OR_RETURN(request.body, decode_request_body(envelope, header, frames));
    if (frames.size() == 2) request.payload = frames[1];
    return request;
}

Result<Reply> decode_reply(std::span<const std::string_view> frames) {
    SB_RETURN_IF_ERROR(check_frames(frames));
    SB_ASSIGN_OR_RETURN(json::Object header, parse_header(frames[0]));
    SB_ASSIGN_OR_RETURN(Envelope envelope, parse_envelope(header));
    Reply reply;
    reply.id = envelope.id;
    SB_ASSIGN_OR_RETURN(reply.body, decode_reply_body(envelope, header, frames));
    if (frames.size() == 2) reply.payload = frames[1];
    return reply;
}

uint64_t peek_request_id(std::string_view header) {
    Result<json::Object> object = parse_header(header);
    if (!object.ok()) return 0;
    Result<int64_t> id = json::get_int(*object, "id", 0, INT64_MAX);
    return id.ok() ? static_cast<uint64_t>(*id) : 0;
}

std::string receipt_signed_bytes(const ReceiptReply& receipt) {
    json::Object o = receipt_object(receipt);
    o["format"] = "stylebridge-receipt";
    o["v"] = kProtocolVersion;
    return json::dump(o);
}

namespace {

// The format and version members every statement starts with; refuses another format.
Status check_statement_format(const json::Object& o, std::string_view format) {
    SB_ASSIGN_OR_RETURN(std::string found, json::get_string(o, "format", 64));
    if (found != format) {
        return invalid("a " + std::string(format) + " was expected, this is " +
                       quote_untrusted(found));
    }
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(o, "v", 0, INT32_MAX));
    if (version != kStatementFormatVersion) {
        return invalid(std::string(format) + " version " + std::to_string(version) +
                       " is not supported (this side reads version " +
                       std::to_string(kStatementFormatVersion) + ")");
    }
    return {};
}

json::Object statement_object(std::string_view format) {
    json::Object o;
    o["format"] = std::string(format);
    o["v"] = kStatementFormatVersion;
    return o;
}

json::Object transfer_receipt_unsigned(const TransferReceipt& r) {
    json::Object o = statement_object(kTransferReceiptFormat);
    o["coordinator_key"] = r.coordinator_key;
    o["client"] = r.client;
    o["from"] = r.from_style;
    o["from_version"] = r.from_version;
    o["to"] = r.to_style;
    o["to_version"] = r.to_version;
    o["request_seq"] = r.request_seq;
    o["motion_sha256"] = r.motion_sha256;
    o["audit_seq"] = r.audit_seq;
    o["audit_hash"] = r.audit_hash;
    o["time"] = r.time;
    o["output_sha256"] = r.output_sha256;
    o["output_bytes"] = r.output_bytes;
    if (!r.worker.empty()) {
        o["worker"] = r.worker;
        o["worker_key"] = r.worker_key;
        o["worker_signature"] = r.worker_signature;
    }
    return o;
}

json::Object audit_head_unsigned(const AuditHead& head) {
    json::Object o = statement_object(kAuditHeadFormat);
    o["coordinator_key"] = head.coordinator_key;
    o["seq"] = head.seq;
    o["hash"] = head.hash;
    o["time"] = head.time;
    return o;
}

}  // namespace

json::Object transfer_receipt_to_json(const TransferReceipt& receipt) {
    json::Object o = transfer_receipt_unsigned(receipt);
    o["signature"] = receipt.signature;
    return o;
}

Result<TransferReceipt> transfer_receipt_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("a transfer receipt must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o,
        {"format", "v", "coordinator_key", "client", "from", "from_version", "to", "to_version",
         "request_seq", "motion_sha256", "audit_seq", "audit_hash", "time", "output_sha256",
         "output_bytes", "worker", "worker_key", "worker_signature", "signature"},
        "transfer receipt"));
    SB_RETURN_IF_ERROR(check_statement_format(o, kTransferReceiptFormat));
    TransferReceipt r;
    SB_ASSIGN_OR_RETURN(r.coordinator_key, get_hex(o, "coordinator_key", 64));
    SB_ASSIGN_OR_RETURN(r.client, get_name(o, "client"));
    SB_ASSIGN_OR_RETURN(r.from_style, get_name(o, "from"));
    SB_ASSIGN_OR_RETURN(r.from_version, json::get_int(o, "from_version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(r.to_style, get_name(o, "to"));
    SB_ASSIGN_OR_RETURN(r.to_version, json::get_int(o, "to_version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(r.request_seq, json::get_int(o, "request_seq", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(r.motion_sha256, get_hex(o, "motion_sha256", 64));
    SB_ASSIGN_OR_RETURN(r.audit_seq, json::get_int(o, "audit_seq", 1, INT64_MAX));
    if (r.audit_seq <= r.request_seq) {
        return invalid("transfer receipt: its reply record (" + std::to_string(r.audit_seq) +
                       ") must follow its request record (" + std::to_string(r.request_seq) + ")");
    }
    SB_ASSIGN_OR_RETURN(r.audit_hash, get_hex(o, "audit_hash", 64));
    SB_ASSIGN_OR_RETURN(r.time, json::get_string(o, "time", 32));
    SB_ASSIGN_OR_RETURN(r.output_sha256, get_hex(o, "output_sha256", 64));
    SB_ASSIGN_OR_RETURN(r.output_bytes, json::get_int(o, "output_bytes", 1,
                                                      static_cast<int64_t>(kMaxPayloadBytes)));
    if (o.contains("worker") || o.contains("worker_key") || o.contains("worker_signature")) {
        SB_ASSIGN_OR_RETURN(r.worker, get_name(o, "worker"));
        SB_ASSIGN_OR_RETURN(r.worker_key, get_hex(o, "worker_key", 64));
        SB_ASSIGN_OR_RETURN(r.worker_signature, get_hex(o, "worker_signature", 128));
    }
    SB_ASSIGN_OR_RETURN(r.signature, get_hex(o, "signature", 128));
    return r;
}

std::string transfer_receipt_signed_bytes(const TransferReceipt& receipt) {
    return json::dump(transfer_receipt_unsigned(receipt));
}

json::Object audit_head_to_json(const AuditHead& head) {
    json::Object o = audit_head_unsigned(head);
    o["signature"] = head.signature;
    return o;
}

Result<AuditHead> audit_head_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("an audit head must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o, {"format", "v", "coordinator_key", "seq", "hash", "time", "signature"}, "audit head"));
    SB_RETURN_IF_ERROR(check_statement_format(o, kAuditHeadFormat));
    AuditHead head;
    SB_ASSIGN_OR_RETURN(head.coordinator_key, get_hex(o, "coordinator_key", 64));
    SB_ASSIGN_OR_RETURN(head.seq, json::get_int(o, "seq", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(head.hash, get_hex(o, "hash", 64));
    SB_ASSIGN_OR_RETURN(head.time, json::get_string(o, "time", 32));
    SB_ASSIGN_OR_RETURN(head.signature, get_hex(o, "signature", 128));
    return head;
}

std::string audit_head_signed_bytes(const AuditHead& head) {
    return json::dump(audit_head_unsigned(head));
}

Result<json::Object> parse_statement(std::string_view text) {
    if (text.size() > kMaxStatementBytes) {
        return invalid("a receipt or head of " + std::to_string(text.size()) +
                       " bytes; they are at most " + std::to_string(kMaxStatementBytes));
    }
    json::ParseOptions options;
    options.max_bytes = kMaxStatementBytes;
    options.max_depth = 2;
    options.max_members = 64;
    Result<json::Value> value = json::parse(text, options);
    if (!value.ok()) return invalid("not valid JSON: " + value.status().message());
    if (!value->is_object()) return invalid("must be a JSON object");
    return std::move(value->as_object());
}

json::Object publish_receipt_to_json(const ReceiptReply& receipt) {
    json::Object o = receipt_object(receipt);
    o["signature"] = receipt.signature;
    if (!receipt.coordinator_key.empty()) o["coordinator_key"] = receipt.coordinator_key;
    return o;
}

Result<ReceiptReply> publish_receipt_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("a publish receipt must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o,
        {"style", "version", "site", "manifest_sha256", "weights_sha256", "audit_seq", "audit_hash",
         "time", "signature", "coordinator_key", "bytes", "resumed_from", "seconds"},
        "publish receipt"));
    SB_ASSIGN_OR_RETURN(ReceiptReply receipt, receipt_fields(o));
    if (o.contains("coordinator_key")) {
        SB_ASSIGN_OR_RETURN(receipt.coordinator_key, get_hex(o, "coordinator_key", 64));
    }
    return receipt;
}

std::string error_code_for(const Status& status) {
    switch (status.code()) {
        case StatusCode::kInvalidArgument:
            return "invalid";
        case StatusCode::kPermissionDenied:
            return "refused";
        case StatusCode::kAlreadyExists:
            return "refused";
        case StatusCode::kCorrupt:
            return "refused";
        case StatusCode::kNotFound:
            return "not-found";
        case StatusCode::kUnavailable:
            return "busy";
        case StatusCode::kTimeout:
            return "busy";
        default:
            return "internal";
    }
}

Status status_from_error(const ErrorReply& error) {
    std::string message = "coordinator: " + error.message;
    if (error.code == "invalid") return Status::invalid_argument(message);
    if (error.code == "refused") return Status::permission_denied(message);
    if (error.code == "not-found") return Status::not_found(message);
    if (error.code == "busy") return Status::unavailable(message);
    return Status::internal(message);
}

json::Value model_info_to_json(const ModelInfo& info) {
    json::Object o;
    o["style"] = info.style;
    o["version"] = info.version;
    o["site"] = info.site;
    o["manifest_sha256"] = info.manifest_sha256;
    o["weights_sha256"] = info.weights_sha256;
    o["weights_bytes"] = info.weights_bytes;
    o["published_at"] = info.published_at;
    if (info.kind != "style") {
        o["kind"] = info.kind;
        if (!info.base.empty()) o["base"] = info.base;
        o["base_sha256"] = info.base_sha256;
    }
    return o;
}

Result<ModelInfo> model_info_from_json(const json::Value& value) {
    if (!value.is_object()) return invalid("a model entry must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(
        json::only_keys(o,
                        {"style", "version", "site", "manifest_sha256", "weights_sha256",
                         "weights_bytes", "published_at", "kind", "base", "base_sha256"},
                        "model entry"));
    ModelInfo info;
    SB_ASSIGN_OR_RETURN(info.style, get_name(o, "style"));
    SB_ASSIGN_OR_RETURN(info.version, json::get_int(o, "version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(info.site, get_name(o, "site"));
    SB_ASSIGN_OR_RETURN(info.manifest_sha256, get_hex(o, "manifest_sha256", 64));
    SB_ASSIGN_OR_RETURN(info.weights_sha256, get_hex(o, "weights_sha256", 64));
    SB_ASSIGN_OR_RETURN(info.weights_bytes, json::get_int(o, "weights_bytes", 0, INT64_MAX));
    SB_ASSIGN_OR_RETURN(info.published_at, json::get_int(o, "published_at", 0, INT64_MAX));
    if (o.count("kind") != 0) {
        SB_ASSIGN_OR_RETURN(info.kind, json::get_string(o, "kind", 16));
        if (info.kind != "base" && info.kind != "adapter") {
            return invalid("field 'kind' of a model entry must be base or adapter");
        }
        if (info.kind == "adapter") {
            SB_ASSIGN_OR_RETURN(info.base, get_name(o, "base"));
        }
        SB_ASSIGN_OR_RETURN(info.base_sha256, get_hex(o, "base_sha256", 64));
    }
    return info;
}

}  // namespace sb::net
