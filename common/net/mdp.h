#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "common/util/status.h"

// Transfer workers: the ZeroMQ Majordomo Protocol (7/MDP 0.2, rfc.zeromq.org/spec/7) between the
// coordinator (the broker: its ROUTER, CURVE + ZAP allowlist, role "worker") and `coordinator
// worker` processes (DEALER), and the StyleBridge bodies it carries. Protocol messages
// (protocol.h) start with a JSON header; MDP messages start with an empty frame, so one socket
// carries both and a peer cannot pass one for the other.
//
// Frames (the ROUTER sees the connection's routing id first; it is not part of MDP):
//   worker -> broker  READY       ""  "MDPW01"  0x01  service
//                     REPLY       ""  "MDPW01"  0x03  job  ""  body...
//                     HEARTBEAT   ""  "MDPW01"  0x04
//                     DISCONNECT  ""  "MDPW01"  0x05
//   broker -> worker  REQUEST     ""  "MDPW01"  0x02  job  ""  body...
//                     HEARTBEAT, DISCONNECT as above
//   worker -> broker as an MDP client of the broker's own service kModelService (the way 8/MMI
//   services are answered by the broker itself):
//                     ""  "MDPC01"  service  body...      reply: the same frames, broker's body
// MDP's "client address" is here the broker's job token: the broker keeps its clients' routing
// ids to itself and answers them in the StyleBridge protocol.
//
// Bodies (each frame bounded; JSON parsed strictly like protocol.h's headers):
//   REQUEST  [job header JSON] [transfer request header (protocol.h)] [BVH text]
//   REPLY    [reply header (protocol.h): transfer-result or error] then, for a transfer-result,
//            [BVH text] [the worker's Ed25519 signature of the result, 128 hex digits:
//            net::sign_worker_result in statements.h]
//   model    request [fetch JSON]; reply [chunk JSON] [bytes], or [error JSON]
// A model is fetched by digest as the stream manifest.json || manifest.sig || weights.safetensors
// in chunks of at most kChunkBytes; the worker checks the digest, the weights' SHA-256 and the
// site's signature (bundle_check.h) before it loads or caches anything.
//
// Heartbeating (Paranoid Pirate, rfc.zeromq.org/spec/6): each side sends HEARTBEAT when it sent
// nothing else for one interval, and takes the other for dead after `liveness` silent intervals;
// a worker then reconnects with a new socket after a delay doubling up to a maximum.
namespace sb::net::mdp {

inline constexpr std::string_view kWorkerProtocol = "MDPW01";
inline constexpr std::string_view kClientProtocol = "MDPC01";
inline constexpr std::string_view kTransferService = "stylebridge.transfer";
inline constexpr std::string_view kModelService = "stylebridge.model";
constexpr int kBodyVersion = 1;

// ---- limits (checked before anything is copied) ---------------------------------------------
constexpr size_t kMaxServiceBytes = 64;
constexpr size_t kMaxJobBytes = 32;   // the job token
constexpr size_t kMaxBodyFrames = 3;  // REQUEST: job header, transfer header, BVH; REPLY: ...,
                                      // result header, BVH, signature
constexpr size_t kMaxFrames = 5 + kMaxBodyFrames;
constexpr size_t kMaxBodyHeaderBytes = 4096;     // job header, fetch and chunk JSON
constexpr size_t kMaxBodyFrameBytes = 8u << 20;  // = protocol.h's kMaxPayloadBytes

enum class Command : uint8_t {
    kReady = 1,
    kRequest = 2,
    kReply = 3,
    kHeartbeat = 4,
    kDisconnect = 5,
};
std::string_view command_name(Command command);

struct WorkerMessage {
    Command command = Command::kHeartbeat;
    std::string service;                 // READY only
    std::string job;                     // REQUEST and REPLY only
    std::vector<std::string_view> body;  // REQUEST and REPLY only; refers into the frames decoded
};
struct ClientMessage {
    std::string service;
    std::vector<std::string_view> body;  // at least one frame
};
using Message = std::variant<WorkerMessage, ClientMessage>;

// True when `frames` start like an MDP message (an empty first frame).
bool looks_like_mdp(std::span<const std::string_view> frames);
// Strict decoder: frame count, every size, the protocol id and command are checked; errors are
// kInvalidArgument with a bounded message (no peer bytes).
Result<Message> decode(std::span<const std::string_view> frames);
// Frames of a message, body copied.
std::vector<std::string> encode(const WorkerMessage& message);
std::vector<std::string> encode(const ClientMessage& message);

// ---- bodies ---------------------------------------------------------------------------------
// A model by name and digest: the worker never loads a model whose manifest has another SHA-256.
struct ModelRef {
    std::string style;
    int64_t version = 0;
    std::string manifest_sha256;  // 64 lower-case hex digits
};

// What the broker adds to the client's transfer request.
struct JobHeader {
    ModelRef from;
    ModelRef to;
    int64_t deadline_ms = 0;          // how long the job may still run on the worker, ms
    double max_motion_seconds = 0;    // the coordinator's limits (limits.h), seconds
    int64_t max_transfer_frames = 0;  // frames after resampling
    int64_t request_seq = 0;          // the audit record of the client's request (the worker's
                                      // transfer-result echoes it as audit_seq)
    // The base models the two styles are adapters of (none for independent models; one when both
    // adapt the same base). A worker fetches and caches them before the adapters.
    std::vector<ModelRef> bases;
};
inline constexpr size_t kMaxJobBases = 2;
std::string encode_job_header(const JobHeader& header);
Result<JobHeader> decode_job_header(std::string_view bytes);

struct ModelFetch {
    ModelRef model;
    uint64_t offset = 0;  // into the stream manifest || signature || weights
};
std::string encode_model_fetch(const ModelFetch& fetch);
Result<ModelFetch> decode_model_fetch(std::string_view bytes);

// One chunk of the stream; the bytes are the next body frame.
struct ModelChunk {
    ModelRef model;
    std::string site;      // the publishing site
    std::string site_key;  // its registered Ed25519 public key, 64 hex digits
    uint64_t manifest_bytes = 0;
    uint64_t signature_bytes = 0;
    uint64_t weights_bytes = 0;
    uint64_t offset = 0;  // of this chunk
    uint64_t total() const { return manifest_bytes + signature_bytes + weights_bytes; }
};
std::string encode_model_chunk(const ModelChunk& chunk);
std::string encode_model_error(const Status& status);
// A chunk, or the broker's refusal as a Status (protocol.h's status_from_error).
Result<ModelChunk> decode_model_reply(std::string_view bytes);

}  // namespace sb::net::mdp
