#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/util/status.h"

// ZeroMQ transport for the protocol in protocol.h: the coordinator's ROUTER (CURVE server, ZAP
// allowlist) and the peers' DEALER (CURVE client pinning the coordinator's key).
//
// Facts this code relies on (libzmq 4.3.4 as Debian ships it, no draft API):
//  - CURVE without a ZAP handler accepts every client key: the handler must be bound on
//    kZapEndpoint in the same context before the ROUTER binds; ZapHandler::start fails otherwise
//    and the server refuses to start.
//  - ZMQ_MAXMSGSIZE bounds each frame, not a message: frame count and total are our own checks
//    (receive_message), and only authenticated peers get that far.
//  - ZMQ_LINGER defaults to infinite: every socket here sets a finite linger.
//  - cppzmq's message_t::gets() throws when "User-Id" is absent: we call zmq_msg_gets().
namespace sb::net {

constexpr const char* kZapEndpoint = "inproc://zeromq.zap.01";
constexpr const char* kZapDomain = "stylebridge";

struct SocketOptions {
    int linger_ms = 200;          // how long close() may wait to flush replies
    int handshake_ms = 5000;      // a CURVE handshake must finish within this
    int reconnect_ms = 100;       // first reconnect delay (peers) ...
    int reconnect_max_ms = 4000;  // ... doubling up to this (exponential backoff)
    // Messages queued per connection each way. With frames of up to kMaxFrameBytes this bounds
    // what one connection can make libzmq buffer before we read it (32 x 8 MiB).
    int high_water_mark = 32;
};

// ---- ZAP (RFC 27) ----------------------------------------------------------------------------
struct ZapRequest {
    std::array<uint8_t, 32> curve_public{};  // the client's CURVE key, proven by the handshake
    std::string address;                     // the client's IP address
};
struct ZapDecision {
    bool allow = false;
    std::string user_id;  // becomes the "User-Id" of every message on that connection
    std::string reason;   // for logs when refused (the client only sees the status)
    // Refused for now, not for the key: a registered key at its connection limit. Sent as ZAP
    // status 500, not RFC 27's 300 (temporary): for 300 libzmq closes the connection without an
    // ERROR, so the client could not tell why; for 500 its HANDSHAKE_FAILED_AUTH event says 500.
    bool temporary = false;
};
constexpr uint32_t kZapStatusBusy = 500;  // what a client sees for ZapDecision::temporary

// Answers ZAP requests on kZapEndpoint in its own thread with `policy`, which must be
// thread-safe (it runs on the ZAP thread). Anything but a well-formed CURVE request is refused.
class ZapHandler {
public:
    using Policy = std::function<ZapDecision(const ZapRequest&)>;
    // Binds kZapEndpoint before returning; fails (and the caller must not serve) when it cannot.
    static Result<std::unique_ptr<ZapHandler>> start(zmq::context_t& context, Policy policy);
    ~ZapHandler();
    ZapHandler(const ZapHandler&) = delete;
    ZapHandler& operator=(const ZapHandler&) = delete;

private:
    ZapHandler(zmq::socket_t socket, Policy policy);
    void run();

    zmq::socket_t socket_;
    Policy policy_;
    std::atomic<bool> stop_{false};
    std::thread thread_;
};

// ---- coordinator side ------------------------------------------------------------------------
// A ROUTER with CURVE server keys, finite linger and frame cap, bound to `endpoint`
// ("tcp://127.0.0.1:5555" or "tcp://127.0.0.1:*"). Returns the endpoint actually bound.
Result<std::string> bind_router(zmq::socket_t& router, const SecretIdentity& identity,
                                const std::string& endpoint, const SocketOptions& options);

// One inbound message from a ROUTER, read frame by frame with our own caps: at most
// kMaxFrames protocol frames and `max_message_bytes` in total are kept; the rest is read and
// dropped (and counted) without being copied, so a hostile peer cannot make us store more.
// (libzmq itself hands a multipart message over only once its last frame has arrived, so what a
// connection can make libzmq buffer is bounded by ZMQ_MAXMSGSIZE per frame and the peer's
// connection is dropped - drop_connection - once it has been seen to exceed the cap.)
struct InboundMessage {
    std::string routing_id;
    std::vector<zmq::message_t>
        frames;                // protocol frames (routing id excluded), at most max_frames
    size_t frame_count = 0;    // protocol frames received, kept or not
    uint64_t total_bytes = 0;  // bytes of all protocol frames received
    std::string sha256;        // over the protocol frames kept, each prefixed by its length
                               // (8 bytes little-endian): the audit's payload digest
    std::optional<std::string> user_id;  // ZAP User-Id of the connection; absent = not ZAP-checked
    int source_fd = -1;  // the TCP connection's descriptor (ZMQ_SRCFD), -1 when unknown
    bool truncated() const { return frame_count > frames.size(); }
    std::vector<std::string_view> views() const;
};
// Reads the message that is waiting on `router` (poll first). Throws zmq::error_t only on a
// socket failure.
// `max_frames` is kMaxFrames for the protocol alone; the coordinator passes mdp::kMaxFrames, so
// a worker's MDP messages (mdp.h) are kept whole (decode_request still refuses more than
// kMaxFrames).
InboundMessage receive_message(zmq::socket_t& router, uint64_t max_message_bytes = kMaxMessageBytes,
                               size_t max_frames = kMaxFrames);
// Shuts down the TCP connection `fd` (from InboundMessage::source_fd or a ROUTER monitor event)
// so libzmq tears it down; the descriptor stays libzmq's to close. No-op for -1.
void drop_connection(int fd);
// Bytes the kernel has received on the TCP connection `fd` so far (Linux TCP_INFO,
// tcpi_bytes_received), nullopt when it cannot say (not a TCP socket, a kernel before 4.1).
// With what the ROUTER has handed over from that connection, it tells how much of a message
// still arriving libzmq holds, which libzmq itself does not expose.
std::optional<uint64_t> tcp_bytes_received(int fd);
// Bytes a frame costs on the wire beyond its own under CURVE: the ZMTP frame header (at most 9),
// the MESSAGE command's name (8), nonce (8), flags (1) and MAC (16).
constexpr uint64_t kCurveFrameOverhead = 42;
// Bytes of a connection's CURVE handshake (greeting, HELLO, INITIATE with its metadata), at most.
constexpr uint64_t kCurveHandshakeBytes = 4096;
// Sends `frames` to the peer `routing_id`; a peer that is gone is not an error (its reply is lost).
void send_to(zmq::socket_t& router, const std::string& routing_id,
             const std::vector<std::string>& frames);

// ---- peer side -------------------------------------------------------------------------------
struct ClientOptions {
    std::string endpoint;                  // tcp://HOST:PORT of the coordinator
    SecretIdentity identity;               // our keys (the CURVE pair is used here)
    std::string coordinator_curve_public;  // pinned: the handshake fails with any other server
    std::chrono::milliseconds connect_timeout{10000};  // to get a first answer at all
    SocketOptions socket;
};

struct ClientReply {
    ReplyBody body;
    std::string payload;
};

// A DEALER's options for `options`: finite linger, frame cap, queue bounds, no queueing before
// the connection is up, reconnect backoff, CURVE client pinning the coordinator's key. Client
// uses it; so does `coordinator worker` (its MDP loop owns its socket).
void configure_dealer(zmq::socket_t& dealer, const ClientOptions& options);

// A DEALER connection to the coordinator. Not thread-safe (one per thread).
// Reconnects by itself (ZeroMQ, with exponential backoff from reconnect_ms to reconnect_max_ms);
// ZMQ_IMMEDIATE keeps requests from being queued on a connection that is not up. When a
// connection that was up drops (a coordinator restart), the DEALER is replaced by a new one:
// libzmq reports the disconnect before it discards the dead connection's queue, and a request
// sent in between would be accepted and lost silently, leaving the call waiting for a reply that
// cannot come.
class Client {
public:
    explicit Client(ClientOptions options);
    ~Client();
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

    // Sends a request and waits up to `timeout` for its reply. With `resend_after_reconnect` the
    // request is sent again when the connection drops and comes back (for idempotent requests:
    // ping, listings, publish-begin and -chunk). Errors:
    //  - kTimeout: "coordinator at tcp://... did not answer within 10 s (is it running? is
    //    --coordinator-key the coordinator's public key?)"
    //  - kPermissionDenied: the coordinator refused our key during the handshake (not registered
    //    or revoked), or refused the request (ErrorReply "refused")
    //  - kUnavailable: the connection dropped while a non-idempotent request was in flight
    //  - the coordinator's ErrorReply as a Status (status_from_error).
    Result<ClientReply> call(const RequestBody& body, std::string_view payload,
                             std::chrono::milliseconds timeout, bool resend_after_reconnect);
    // call() with the connect timeout for the first contact: ping and return the pong.
    Result<PongReply> ping();

    const std::string& endpoint() const { return options_.endpoint; }

private:
    // What a monitor event means for the call that reads it.
    enum class LinkChange { kNone, kLost, kKeyRefused };

    Status open();
    void close_socket();
    // The next event of the connection's monitor (nullopt when none is waiting); updates the
    // connection flags; `value` gets the event's value (the ZAP status of a refusal).
    std::optional<LinkChange> read_event(uint32_t& value);
    Status key_refused(uint32_t zap_status) const;
    std::string no_answer_message(std::chrono::milliseconds waited) const;

    ClientOptions options_;
    zmq::context_t context_;
    std::optional<zmq::socket_t> dealer_;
    std::optional<zmq::socket_t> monitor_;
    uint64_t next_id_ = 1;
    bool connected_ = false;      // this socket's handshake succeeded, no disconnect since
    bool tcp_connected_ = false;  // reached the port at least once
    bool handshook_ = false;      // a handshake succeeded at least once
};

}  // namespace sb::net
