#include "common/net/transport.h"

// <linux/tcp.h>, not <netinet/tcp.h>: glibc's tcp_info lacks tcpi_bytes_received.
#include <linux/tcp.h>
#include <netinet/in.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <zmq.h>

#include <atomic>
#include <cstddef>
#include <cstring>
#include <zmq_addon.hpp>

#include "common/util/digest.h"

namespace sb::net {

namespace {

std::atomic<uint64_t> g_monitor_counter{0};

void apply_common(zmq::socket_t& socket, const SocketOptions& options) {
    socket.set(zmq::sockopt::linger, options.linger_ms);
    socket.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(kSocketMaxMessageSize));
    socket.set(zmq::sockopt::handshake_ivl, options.handshake_ms);
    socket.set(zmq::sockopt::sndhwm, options.high_water_mark);
    socket.set(zmq::sockopt::rcvhwm, options.high_water_mark);
}

std::string frame_text(const zmq::message_t& message) {
    return std::string(static_cast<const char*>(message.data()), message.size());
}

// Views of `frames` for zmq::send_multipart (the strings must outlive the send).
std::vector<zmq::const_buffer> frame_buffers(const std::vector<std::string>& frames) {
    std::vector<zmq::const_buffer> buffers;
    buffers.reserve(frames.size() + 1);
    for (const std::string& frame : frames) buffers.push_back(zmq::buffer(frame));
    return buffers;
}

void hash_frame(util::Sha256& hash, std::string_view bytes) {
    uint8_t length[8];
    uint64_t n = bytes.size();
    for (int i = 0; i < 8; ++i) length[i] = static_cast<uint8_t>(n >> (8 * i));
    hash.update(std::span<const uint8_t>(length, 8));
    hash.update(bytes);
}

std::string seconds_text(std::chrono::milliseconds ms) {
    char text[32];
    double s = static_cast<double>(ms.count()) / 1000.0;
    if (ms.count() % 1000 == 0)
        std::snprintf(text, sizeof(text), "%.0f s", s);
    else
        std::snprintf(text, sizeof(text), "%.1f s", s);
    return text;
}

}  // namespace

// ---- ZAP -------------------------------------------------------------------------------------

Result<std::unique_ptr<ZapHandler>> ZapHandler::start(zmq::context_t& context, Policy policy) {
    zmq::socket_t socket(context, zmq::socket_type::rep);
    socket.set(zmq::sockopt::linger, 0);
    try {
        socket.bind(kZapEndpoint);
    } catch (const zmq::error_t& e) {
        return Status::unavailable(std::string("cannot bind the ZAP handler on ") + kZapEndpoint +
                                   ": " + e.what() + "; refusing to serve without authentication");
    }
    return std::unique_ptr<ZapHandler>(new ZapHandler(std::move(socket), std::move(policy)));
}

ZapHandler::ZapHandler(zmq::socket_t socket, Policy policy)
    : socket_(std::move(socket)), policy_(std::move(policy)) {
    thread_ = std::thread([this] { run(); });
}

ZapHandler::~ZapHandler() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
}

void ZapHandler::run() {
    // The socket moved to this thread at construction (thread start is a full barrier).
    while (!stop_) {
        zmq::pollitem_t item{socket_.handle(), 0, ZMQ_POLLIN, 0};
        try {
            zmq::poll(&item, 1, std::chrono::milliseconds(100));
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            if (e.num() == ETERM) return;
            spdlog::error("ZAP handler: poll failed: {}", e.what());
            return;
        }
        if ((item.revents & ZMQ_POLLIN) == 0) continue;
        // RFC 27: version, request id, domain, address, identity, mechanism, credentials...
        std::vector<std::string> frames;
        try {
            while (true) {
                zmq::message_t part;
                if (!socket_.recv(part, zmq::recv_flags::none)) break;
                if (frames.size() < 8) frames.push_back(frame_text(part));
                if (!part.more()) break;
            }
        } catch (const zmq::error_t& e) {
            if (e.num() == ETERM) return;
            spdlog::error("ZAP handler: receive failed: {}", e.what());
            continue;
        }
        std::string request_id = frames.size() > 1 ? frames[1] : "";
        ZapDecision decision;
        if (frames.size() != 7 || frames[0] != "1.0" || frames[5] != "CURVE" ||
            frames[6].size() != 32) {
            decision.reason = "not a CURVE ZAP request";
        } else {
            ZapRequest request;
            std::memcpy(request.curve_public.data(), frames[6].data(), 32);
            request.address = frames[3];
            try {
                decision = policy_(request);
            } catch (const std::exception& e) {
                decision = ZapDecision{false, "", std::string("policy failed: ") + e.what()};
            }
        }
        bool allow = decision.allow && !decision.user_id.empty();
        const char* status = allow ? "200" : decision.temporary ? "500" : "400";
        const char* text = allow                ? "OK"
                           : decision.temporary ? "too many connections of this key"
                                                : "key not allowed";
        std::vector<std::string> reply = {
            "1.0", request_id, status, text, allow ? decision.user_id : "", ""};
        try {
            (void)zmq::send_multipart(socket_, frame_buffers(reply));
        } catch (const zmq::error_t& e) {
            if (e.num() == ETERM) return;
            spdlog::error("ZAP handler: reply failed: {}", e.what());
        }
    }
}

// ---- coordinator side ------------------------------------------------------------------------

Result<std::string> bind_router(zmq::socket_t& router, const SecretIdentity& identity,
                                const std::string& endpoint, const SocketOptions& options) {
    apply_common(router, options);
    router.set(zmq::sockopt::curve_server, 1);
    router.set(zmq::sockopt::curve_secretkey, identity.curve_secret);
    router.set(zmq::sockopt::zap_domain, kZapDomain);
    // A peer that reconnects (same routing id is not used: ids are assigned) and a reply to a
    // peer that is gone is dropped rather than blocking.
    router.set(zmq::sockopt::router_mandatory, 0);
    try {
        router.bind(endpoint);
    } catch (const zmq::error_t& e) {
        return Status::unavailable("cannot bind " + endpoint + ": " + e.what() +
                                   " (port in use? a wrong address?)");
    }
    return router.get(zmq::sockopt::last_endpoint);
}

std::vector<std::string_view> InboundMessage::views() const {
    std::vector<std::string_view> out;
    out.reserve(frames.size());
    for (const zmq::message_t& f : frames) {
        out.emplace_back(static_cast<const char*>(f.data()), f.size());
    }
    return out;
}

InboundMessage receive_message(zmq::socket_t& router, uint64_t max_message_bytes,
                               size_t max_frames) {
    InboundMessage message;
    util::Sha256 hash;
    bool first = true;
    uint64_t kept_bytes = 0;
    bool dropping = false;  // once a frame is dropped, so is the rest of the message
    while (true) {
        zmq::message_t part;
        if (!router.recv(part, zmq::recv_flags::dontwait)) break;
        bool more = part.more();
        if (first) {
            message.routing_id = frame_text(part);
            first = false;
        } else {
            if (message.frame_count == 0) {
                const char* user_id = zmq_msg_gets(part.handle(), "User-Id");
                if (user_id != nullptr) message.user_id = std::string(user_id);
                message.source_fd = zmq_msg_get(part.handle(), ZMQ_SRCFD);
            }
            ++message.frame_count;
            message.total_bytes += part.size();
            // Frames past the caps are neither kept nor hashed: the digest is over what was kept.
            if (!dropping && message.frames.size() < max_frames &&
                kept_bytes + part.size() <= max_message_bytes) {
                hash_frame(hash,
                           std::string_view(static_cast<const char*>(part.data()), part.size()));
                kept_bytes += part.size();
                message.frames.push_back(std::move(part));
            } else {
                dropping = true;
            }
        }
        if (!more) break;
    }
    message.sha256 = util::to_hex(hash.finish());
    return message;
}

void drop_connection(int fd) {
    if (fd >= 0) (void)::shutdown(fd, SHUT_RDWR);
}

std::optional<uint64_t> tcp_bytes_received(int fd) {
    if (fd < 0) return std::nullopt;
    struct tcp_info info {};
    socklen_t length = sizeof(info);
    if (::getsockopt(fd, IPPROTO_TCP, TCP_INFO, &info, &length) != 0) return std::nullopt;
    if (length <
        offsetof(struct tcp_info, tcpi_bytes_received) + sizeof(info.tcpi_bytes_received)) {
        return std::nullopt;
    }
    return info.tcpi_bytes_received;
}

void send_to(zmq::socket_t& router, const std::string& routing_id,
             const std::vector<std::string>& frames) {
    std::vector<zmq::const_buffer> parts = frame_buffers(frames);
    parts.insert(parts.begin(), zmq::buffer(routing_id));
    try {
        (void)zmq::send_multipart(router, parts, zmq::send_flags::dontwait);
    } catch (const zmq::error_t& e) {
        if (e.num() != EHOSTUNREACH && e.num() != EAGAIN) throw;
        spdlog::warn("reply to a peer that is gone or not reading was dropped: {}", e.what());
    }
}

// ---- peer side -------------------------------------------------------------------------------

void configure_dealer(zmq::socket_t& dealer, const ClientOptions& options) {
    apply_common(dealer, options.socket);
    dealer.set(zmq::sockopt::immediate, 1);
    dealer.set(zmq::sockopt::reconnect_ivl, options.socket.reconnect_ms);
    dealer.set(zmq::sockopt::reconnect_ivl_max, options.socket.reconnect_max_ms);
    dealer.set(zmq::sockopt::curve_serverkey, options.coordinator_curve_public);
    dealer.set(zmq::sockopt::curve_publickey, options.identity.public_identity.curve_public);
    dealer.set(zmq::sockopt::curve_secretkey, options.identity.curve_secret);
}

Client::Client(ClientOptions options) : options_(std::move(options)), context_(1) {}

Client::~Client() {
    monitor_.reset();
    dealer_.reset();
    context_.shutdown();
}

Status Client::open() {
    if (dealer_) return {};
    try {
        zmq::socket_t dealer(context_, zmq::socket_type::dealer);
        configure_dealer(dealer, options_);
        std::string monitor_endpoint =
            "inproc://sb-client-monitor-" + std::to_string(g_monitor_counter++);
        if (zmq_socket_monitor(dealer.handle(), monitor_endpoint.c_str(),
                               ZMQ_EVENT_CONNECTED | ZMQ_EVENT_DISCONNECTED |
                                   ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH |
                                   ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL |
                                   ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL) != 0) {
            return Status::internal(std::string("cannot monitor the connection: ") +
                                    zmq_strerror(zmq_errno()));
        }
        zmq::socket_t monitor(context_, zmq::socket_type::pair);
        monitor.set(zmq::sockopt::linger, 0);
        monitor.connect(monitor_endpoint);
        dealer.connect(options_.endpoint);
        dealer_ = std::move(dealer);
        monitor_ = std::move(monitor);
    } catch (const zmq::error_t& e) {
        return Status::invalid_argument("cannot connect to " + options_.endpoint + ": " + e.what() +
                                        " (expected tcp://HOST:PORT)");
    }
    return {};
}

std::string Client::no_answer_message(std::chrono::milliseconds waited) const {
    std::string base =
        "coordinator at " + options_.endpoint + " did not answer within " + seconds_text(waited);
    if (handshook_) return base + " (it may be busy or gone; try again, or raise --timeout)";
    if (tcp_connected_) {
        return base +
               " (the port answered but the secure handshake never completed: is "
               "--coordinator-key the coordinator's public key?)";
    }
    return base + " (is it running? is --coordinator-key the coordinator's public key?)";
}

void Client::close_socket() {
    monitor_.reset();
    dealer_.reset();
    connected_ = false;
}

std::optional<Client::LinkChange> Client::read_event(uint32_t& value) {
    zmq::message_t event_frame;
    zmq::message_t address_frame;
    if (!monitor_->recv(event_frame, zmq::recv_flags::dontwait)) return std::nullopt;
    if (event_frame.more()) (void)monitor_->recv(address_frame, zmq::recv_flags::dontwait);
    if (event_frame.size() < 6) return LinkChange::kNone;
    uint16_t event = 0;
    std::memcpy(&event, event_frame.data(), 2);
    std::memcpy(&value, static_cast<const char*>(event_frame.data()) + 2, 4);
    switch (event) {
        case ZMQ_EVENT_CONNECTED:
            tcp_connected_ = true;
            return LinkChange::kNone;
        case ZMQ_EVENT_HANDSHAKE_SUCCEEDED:
            connected_ = true;
            handshook_ = true;
            return LinkChange::kNone;
        case ZMQ_EVENT_HANDSHAKE_FAILED_AUTH:
            return LinkChange::kKeyRefused;
        case ZMQ_EVENT_DISCONNECTED: {
            // Only a connection that completed its handshake can have carried a request (with
            // ZMQ_IMMEDIATE no pipe exists before that); failed handshakes are libzmq's to retry.
            bool was_up = connected_;
            connected_ = false;
            return was_up ? LinkChange::kLost : LinkChange::kNone;
        }
        default:
            return LinkChange::kNone;
    }
}

Status Client::key_refused(uint32_t zap_status) const {
    if (zap_status == kZapStatusBusy) {
        return Status::unavailable(
            "coordinator at " + options_.endpoint +
            " refused this connection for now (ZAP status 500): this key already has as many "
            "connections open as the coordinator allows (max_connections_per_key); close one "
            "and try again");
    }
    return Status::permission_denied(
        "coordinator at " + options_.endpoint + " refused this key (ZAP status " +
        std::to_string(zap_status) +
        "): is it registered (`coordinator sites add --pub FILE`) and not revoked?");
}

Result<ClientReply> Client::call(const RequestBody& body, std::string_view payload,
                                 std::chrono::milliseconds timeout, bool resend_after_reconnect) {
    SB_RETURN_IF_ERROR(open());
    // A connection that dropped while no call was waiting is dealt with before anything is sent,
    // so this request does not go into the dead connection's queue.
    uint32_t value = 0;
    while (std::optional<LinkChange> change = read_event(value)) {
        if (*change == LinkChange::kKeyRefused) return key_refused(value);
        if (*change == LinkChange::kLost) {
            close_socket();
            SB_RETURN_IF_ERROR(open());
        }
    }
    Request request;
    request.id = next_id_++;
    request.body = body;
    request.payload = payload;
    std::vector<std::string> frames = encode_request(request);
    std::string kind(request_kind(body));

    auto start = std::chrono::steady_clock::now();
    auto deadline = start + timeout;
    bool sent = false;
    while (true) {
        if (!sent) {
            // With ZMQ_IMMEDIATE the message is refused (EAGAIN, nullopt) while no connection is
            // up. A message is queued whole or not at all: the high-water mark is checked at its
            // first frame only.
            try {
                sent =
                    zmq::send_multipart(*dealer_, frame_buffers(frames), zmq::send_flags::dontwait)
                        .has_value();
            } catch (const zmq::error_t& e) {
                if (e.num() != EINTR) throw;
            }
        }
        auto now = std::chrono::steady_clock::now();
        if (now >= deadline) {
            return Status::timeout(no_answer_message(timeout) + " [" + kind + "]");
        }
        auto wait = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now);
        if (!sent) wait = std::min(wait, std::chrono::milliseconds(50));
        zmq::pollitem_t items[2] = {{dealer_->handle(), 0, ZMQ_POLLIN, 0},
                                    {monitor_->handle(), 0, ZMQ_POLLIN, 0}};
        try {
            zmq::poll(items, 2, wait);
        } catch (const zmq::error_t& e) {
            if (e.num() == EINTR) continue;
            throw;
        }
        if (items[0].revents & ZMQ_POLLIN) {
            std::vector<zmq::message_t> parts;
            size_t count = 0;
            while (true) {
                zmq::message_t part;
                if (!dealer_->recv(part, zmq::recv_flags::dontwait)) break;
                bool more = part.more();
                if (++count <= kMaxFrames) parts.push_back(std::move(part));
                if (!more) break;
            }
            if (count > kMaxFrames) {
                return Status::invalid_argument("coordinator sent a reply of " +
                                                std::to_string(count) + " frames");
            }
            std::vector<std::string_view> views;
            for (const auto& p : parts)
                views.emplace_back(static_cast<const char*>(p.data()), p.size());
            Result<Reply> reply = decode_reply(views);
            if (!reply.ok()) {
                return reply.status().with_prefix("coordinator sent a malformed reply to " + kind);
            }
            if (reply->id != request.id) continue;  // a late reply to an earlier attempt
            if (const auto* error = std::get_if<ErrorReply>(&reply->body)) {
                return status_from_error(*error);
            }
            return ClientReply{std::move(reply->body), std::string(reply->payload)};
        }
        if (items[1].revents & ZMQ_POLLIN) {
            std::optional<LinkChange> change = read_event(value);
            if (change == LinkChange::kKeyRefused) return key_refused(value);
            if (change != LinkChange::kLost) continue;
            // libzmq reports the disconnect before it discards the dead connection's queue, and
            // a send in between is accepted into that queue and lost without a trace. A new
            // socket has no such queue: a send it accepts goes to a connection that is up. (Also
            // when this call gives up: the next one must not send into the old socket either.)
            close_socket();
            SB_RETURN_IF_ERROR(open());
            if (sent) {
                if (!resend_after_reconnect) {
                    return Status::unavailable("connection to coordinator at " + options_.endpoint +
                                               " dropped while waiting for the reply to " + kind +
                                               "; it may or may not have been applied");
                }
                spdlog::warn("connection to {} dropped; will resend {} after reconnecting",
                             options_.endpoint, kind);
                sent = false;
            }
        }
    }
}

Result<PongReply> Client::ping() {
    SB_ASSIGN_OR_RETURN(ClientReply reply,
                        call(PingRequest{}, {}, options_.connect_timeout, /*resend=*/true));
    if (auto* pong = std::get_if<PongReply>(&reply.body)) return *pong;
    return Status::invalid_argument("coordinator answered ping with " +
                                    std::string(reply_kind(reply.body)));
}

}  // namespace sb::net
