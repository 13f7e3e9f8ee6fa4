#include "common/net/mdp.h"

#include <cmath>

#include "common/net/protocol.h"
#include "common/util/json.h"

namespace sb::net::mdp {

namespace {

Status invalid(std::string message) {
    return Status::invalid_argument("mdp: " + std::move(message));
}

bool is_hex(std::string_view text, size_t length) {
    if (text.size() != length) return false;
    for (char c : text) {
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    }
    return true;
}

// Service names and job tokens: 1..max printable ASCII without spaces.
bool is_token(std::string_view text, size_t max_length) {
    if (text.empty() || text.size() > max_length) return false;
    for (char c : text) {
        if (c <= ' ' || c > '~') return false;
    }
    return true;
}

Result<json::Object> parse_body_header(std::string_view bytes, std::string_view what) {
    if (bytes.size() > kMaxBodyHeaderBytes) {
        return invalid(std::string(what) + " of " + std::to_string(bytes.size()) +
                       " bytes exceeds the limit of " + std::to_string(kMaxBodyHeaderBytes));
    }
    json::ParseOptions options;
    options.max_bytes = kMaxBodyHeaderBytes;
    options.max_depth = 3;
    options.max_members = 64;
    Result<json::Value> value = json::parse(bytes, options);
    if (!value.ok()) return invalid(std::string(what) + " is not valid JSON");
    if (!value->is_object()) return invalid(std::string(what) + " must be a JSON object");
    json::Object object = std::move(value->as_object());
    Result<int64_t> version = json::get_int(object, "v", 0, INT32_MAX);
    if (!version.ok()) return invalid(std::string(what) + ": " + version.status().message());
    if (*version != kBodyVersion) {
        return invalid(std::string(what) + " version " + std::to_string(*version) +
                       " is not supported (this side speaks " + std::to_string(kBodyVersion) +
                       "; run the same release on the coordinator and its workers)");
    }
    return object;
}

json::Object body_object() {
    json::Object o;
    o["v"] = kBodyVersion;
    return o;
}

json::Object model_ref_object(const ModelRef& ref) {
    json::Object o;
    o["style"] = ref.style;
    o["version"] = ref.version;
    o["manifest_sha256"] = ref.manifest_sha256;
    return o;
}

Result<std::string> get_hex(const json::Object& o, std::string_view key, size_t length) {
    SB_ASSIGN_OR_RETURN(std::string text, json::get_string(o, key, length));
    if (!is_hex(text, length)) {
        return invalid("field '" + std::string(key) + "' must be " + std::to_string(length) +
                       " lower-case hex digits");
    }
    return text;
}

Result<std::string> get_name(const json::Object& o, std::string_view key) {
    SB_ASSIGN_OR_RETURN(std::string name, json::get_string(o, key, kMaxNameLength));
    if (!is_valid_name(name)) {
        return invalid("field '" + std::string(key) + "' is not a valid name");
    }
    return name;
}

Result<ModelRef> model_ref_from(const json::Object& parent, std::string_view key) {
    SB_ASSIGN_OR_RETURN(const json::Object* o, json::get_object(parent, key));
    SB_RETURN_IF_ERROR(json::only_keys(*o, {"style", "version", "manifest_sha256"}, key));
    ModelRef ref;
    SB_ASSIGN_OR_RETURN(ref.style, get_name(*o, "style"));
    SB_ASSIGN_OR_RETURN(ref.version, json::get_int(*o, "version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(ref.manifest_sha256, get_hex(*o, "manifest_sha256", 64));
    return ref;
}

constexpr uint64_t kMaxStreamPart = 2ull << 30;  // = bundle_check.h's weights bound

}  // namespace

std::string_view command_name(Command command) {
    switch (command) {
        case Command::kReady:
            return "READY";
        case Command::kRequest:
            return "REQUEST";
        case Command::kReply:
            return "REPLY";
        case Command::kHeartbeat:
            return "HEARTBEAT";
        case Command::kDisconnect:
            return "DISCONNECT";
    }
    return "?";
}

bool looks_like_mdp(std::span<const std::string_view> frames) {
    return !frames.empty() && frames[0].empty();
}

Result<Message> decode(std::span<const std::string_view> frames) {
    if (frames.size() < 3) {
        return invalid("message of " + std::to_string(frames.size()) + " frames; at least 3");
    }
    if (frames.size() > kMaxFrames) {
        return invalid("message of " + std::to_string(frames.size()) + " frames; at most " +
                       std::to_string(kMaxFrames));
    }
    if (!frames[0].empty()) return invalid("frame 0 must be empty");
    for (std::string_view frame : frames) {
        if (frame.size() > kMaxBodyFrameBytes) {
            return invalid("frame of " + std::to_string(frame.size()) +
                           " bytes exceeds the limit of " + std::to_string(kMaxBodyFrameBytes));
        }
    }
    if (frames[1] == kClientProtocol) {
        if (!is_token(frames[2], kMaxServiceBytes)) return invalid("malformed service name");
        if (frames.size() < 4 || frames.size() - 3 > kMaxBodyFrames) {
            return invalid("a client message carries 1 to " + std::to_string(kMaxBodyFrames) +
                           " body frames");
        }
        ClientMessage message;
        message.service = std::string(frames[2]);
        message.body.assign(frames.begin() + 3, frames.end());
        return Message(std::move(message));
    }
    if (frames[1] != kWorkerProtocol)
        return invalid("unknown protocol (expected MDPW01 or MDPC01)");
    if (frames[2].size() != 1 || frames[2][0] < 1 || frames[2][0] > 5) {
        return invalid("unknown worker command");
    }
    WorkerMessage message;
    message.command = static_cast<Command>(frames[2][0]);
    auto exactly = [&](size_t count) -> Status {
        if (frames.size() != count) {
            return invalid(std::string(command_name(message.command)) + " has " +
                           std::to_string(count) + " frames, got " + std::to_string(frames.size()));
        }
        return {};
    };
    switch (message.command) {
        case Command::kReady:
            SB_RETURN_IF_ERROR(exactly(4));
            if (!is_token(frames[3], kMaxServiceBytes)) return invalid("malformed service name");
            message.service = std::string(frames[3]);
            break;
        case Command::kRequest:
        case Command::kReply:
            if (frames.size() < 6) {
                return invalid(std::string(command_name(message.command)) +
                               " needs a job, an empty frame and a body");
            }
            if (!is_token(frames[3], kMaxJobBytes)) return invalid("malformed job token");
            if (!frames[4].empty()) return invalid("the frame after the job must be empty");
            message.job = std::string(frames[3]);
            message.body.assign(frames.begin() + 5, frames.end());
            break;
        case Command::kHeartbeat:
        case Command::kDisconnect:
            SB_RETURN_IF_ERROR(exactly(3));
            break;
    }
    return Message(std::move(message));
}

std::vector<std::string> encode(const WorkerMessage& message) {
    std::vector<std::string> frames{"", std::string(kWorkerProtocol),
                                    std::string(1, static_cast<char>(message.command))};
    if (message.command == Command::kReady) frames.push_back(message.service);
    if (message.command == Command::kRequest || message.command == Command::kReply) {
        frames.push_back(message.job);
        frames.emplace_back();
        for (std::string_view part : message.body) frames.emplace_back(part);
    }
    return frames;
}

std::vector<std::string> encode(const ClientMessage& message) {
    std::vector<std::string> frames{"", std::string(kClientProtocol), message.service};
    for (std::string_view part : message.body) frames.emplace_back(part);
    return frames;
}

std::string encode_job_header(const JobHeader& header) {
    json::Object o = body_object();
    o["from"] = model_ref_object(header.from);
    o["to"] = model_ref_object(header.to);
    o["deadline_ms"] = header.deadline_ms;
    o["max_motion_seconds"] = header.max_motion_seconds;
    o["max_transfer_frames"] = header.max_transfer_frames;
    o["request_seq"] = header.request_seq;
    if (!header.bases.empty()) {
        json::Array bases;
        for (const ModelRef& base : header.bases) bases.push_back(model_ref_object(base));
        o["bases"] = std::move(bases);
    }
    return json::dump(o);
}

Result<JobHeader> decode_job_header(std::string_view bytes) {
    SB_ASSIGN_OR_RETURN(json::Object o, parse_body_header(bytes, "job header"));
    SB_RETURN_IF_ERROR(json::only_keys(o,
                                       {"v", "from", "to", "deadline_ms", "max_motion_seconds",
                                        "max_transfer_frames", "request_seq", "bases"},
                                       "job header"));
    JobHeader header;
    SB_ASSIGN_OR_RETURN(header.from, model_ref_from(o, "from"));
    SB_ASSIGN_OR_RETURN(header.to, model_ref_from(o, "to"));
    SB_ASSIGN_OR_RETURN(header.deadline_ms, json::get_int(o, "deadline_ms", 0, 86'400'000));
    SB_ASSIGN_OR_RETURN(header.max_motion_seconds, json::get_double(o, "max_motion_seconds"));
    if (!std::isfinite(header.max_motion_seconds) || header.max_motion_seconds <= 0 ||
        header.max_motion_seconds > 86'400) {
        return invalid("field 'max_motion_seconds' must be in (0, 86400]");
    }
    SB_ASSIGN_OR_RETURN(header.max_transfer_frames,
                        json::get_int(o, "max_transfer_frames", 1, 100'000'000));
    SB_ASSIGN_OR_RETURN(header.request_seq, json::get_int(o, "request_seq", 1, INT64_MAX));
    if (o.count("bases") != 0) {
        SB_ASSIGN_OR_RETURN(const json::Array* bases, json::get_array(o, "bases", kMaxJobBases));
        for (const json::Value& value : *bases) {
            if (!value.is_object()) return invalid("field 'bases' must hold model objects");
            json::Object holder;
            holder["base"] = value;
            SB_ASSIGN_OR_RETURN(ModelRef ref, model_ref_from(holder, "base"));
            header.bases.push_back(std::move(ref));
        }
    }
    return header;
}

std::string encode_model_fetch(const ModelFetch& fetch) {
    json::Object o = body_object();
    o["model"] = model_ref_object(fetch.model);
    o["offset"] = static_cast<int64_t>(fetch.offset);
    return json::dump(o);
}

Result<ModelFetch> decode_model_fetch(std::string_view bytes) {
    SB_ASSIGN_OR_RETURN(json::Object o, parse_body_header(bytes, "model fetch"));
    SB_RETURN_IF_ERROR(json::only_keys(o, {"v", "model", "offset"}, "model fetch"));
    ModelFetch fetch;
    SB_ASSIGN_OR_RETURN(fetch.model, model_ref_from(o, "model"));
    SB_ASSIGN_OR_RETURN(int64_t offset,
                        json::get_int(o, "offset", 0, static_cast<int64_t>(3 * kMaxStreamPart)));
    fetch.offset = static_cast<uint64_t>(offset);
    return fetch;
}

std::string encode_model_chunk(const ModelChunk& chunk) {
    json::Object o = body_object();
    o["model"] = model_ref_object(chunk.model);
    o["site"] = chunk.site;
    o["site_key"] = chunk.site_key;
    o["manifest_bytes"] = static_cast<int64_t>(chunk.manifest_bytes);
    o["signature_bytes"] = static_cast<int64_t>(chunk.signature_bytes);
    o["weights_bytes"] = static_cast<int64_t>(chunk.weights_bytes);
    o["offset"] = static_cast<int64_t>(chunk.offset);
    return json::dump(o);
}

std::string encode_model_error(const Status& status) {
    json::Object o = body_object();
    o["error"] = error_code_for(status);
    o["message"] = safe_message(status.message());
    return json::dump(o);
}

Result<ModelChunk> decode_model_reply(std::string_view bytes) {
    SB_ASSIGN_OR_RETURN(json::Object o, parse_body_header(bytes, "model reply"));
    if (o.contains("error")) {
        SB_RETURN_IF_ERROR(json::only_keys(o, {"v", "error", "message"}, "model reply"));
        ErrorReply error;
        SB_ASSIGN_OR_RETURN(error.code, json::get_string(o, "error", 16));
        SB_ASSIGN_OR_RETURN(error.message, json::get_string(o, "message", kMaxErrorMessage));
        return status_from_error(error);
    }
    SB_RETURN_IF_ERROR(json::only_keys(o,
                                       {"v", "model", "site", "site_key", "manifest_bytes",
                                        "signature_bytes", "weights_bytes", "offset"},
                                       "model reply"));
    ModelChunk chunk;
    SB_ASSIGN_OR_RETURN(chunk.model, model_ref_from(o, "model"));
    SB_ASSIGN_OR_RETURN(chunk.site, get_name(o, "site"));
    SB_ASSIGN_OR_RETURN(chunk.site_key, get_hex(o, "site_key", 64));
    const auto max_part = static_cast<int64_t>(kMaxStreamPart);
    SB_ASSIGN_OR_RETURN(int64_t manifest, json::get_int(o, "manifest_bytes", 2, 1 << 20));
    SB_ASSIGN_OR_RETURN(int64_t signature, json::get_int(o, "signature_bytes", 64, 64));
    SB_ASSIGN_OR_RETURN(int64_t weights, json::get_int(o, "weights_bytes", 8, max_part));
    SB_ASSIGN_OR_RETURN(int64_t offset, json::get_int(o, "offset", 0, 3 * max_part));
    chunk.manifest_bytes = static_cast<uint64_t>(manifest);
    chunk.signature_bytes = static_cast<uint64_t>(signature);
    chunk.weights_bytes = static_cast<uint64_t>(weights);
    chunk.offset = static_cast<uint64_t>(offset);
    if (chunk.offset > chunk.total()) return invalid("chunk offset past the end of the model");
    return chunk;
}

}  // namespace sb::net::mdp
