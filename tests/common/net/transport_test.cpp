#include "common/net/transport.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <set>
#include <thread>

using namespace sb;
using namespace sb::net;
using namespace std::chrono_literals;

namespace {

// A coordinator stand-in on 127.0.0.1 over real CURVE + ZAP: it answers ping with pong, except
// that it takes the first copy of every request id it sees and then goes away without answering,
// as a coordinator killed mid-request does: it closes its socket (linger 0, so the peer sees the
// connection drop) and binds a new one on the same port. Resent copies are answered.
class RestartingServer {
public:
    RestartingServer() {
        auto identity = generate_identity();
        REQUIRE(identity.ok());
        identity_ = *identity;
        auto zap = ZapHandler::start(context_, [](const ZapRequest&) {
            return ZapDecision{true, "clinic-a", ""};
        });
        REQUIRE(zap.ok());
        zap_ = std::move(*zap);
        router_.emplace(context_, zmq::socket_type::router);
        auto bound = bind_router(*router_, identity_, "tcp://127.0.0.1:*", SocketOptions{});
        REQUIRE(bound.ok());
        endpoint_ = *bound;
        thread_ = std::thread([this] { run(); });
    }
    ~RestartingServer() {
        stop_ = true;
        thread_.join();
        router_.reset();
        zap_.reset();
        context_.shutdown();
    }

    ClientOptions client_options() const {
        auto peer = generate_identity();
        REQUIRE(peer.ok());
        ClientOptions options;
        options.endpoint = endpoint_;
        options.identity = *peer;
        options.coordinator_curve_public = identity_.public_identity.curve_public;
        options.connect_timeout = 10s;
        return options;
    }
    int restarts() const { return restarts_; }
    int answered() const { return answered_; }
    bool rebind_failed() const { return rebind_failed_; }

private:
    void run() {
        std::set<uint64_t> seen;
        while (!stop_) {
            zmq::pollitem_t item{router_->handle(), 0, ZMQ_POLLIN, 0};
            zmq::poll(&item, 1, 20ms);
            if ((item.revents & ZMQ_POLLIN) == 0) continue;
            InboundMessage message = receive_message(*router_);
            std::vector<std::string_view> views = message.views();
            Result<Request> request = decode_request(views);
            if (!request.ok()) continue;
            if (seen.insert(request->id).second) {
                if (!restart()) return;
                continue;
            }
            Reply reply;
            reply.id = request->id;
            reply.body = PongReply{message.user_id.value_or(""), "site", "restarting-server"};
            ++answered_;  // before the reply: the test reads it once the reply is in
            send_to(*router_, message.routing_id, encode_reply(reply));
        }
    }

    bool restart() {
        router_->set(zmq::sockopt::linger, 0);
        router_.reset();
        ++restarts_;
        // libzmq closes the listener in its I/O thread: the port may be busy for a moment.
        for (int attempt = 0; attempt < 200; ++attempt) {
            router_.emplace(context_, zmq::socket_type::router);
            if (bind_router(*router_, identity_, endpoint_, SocketOptions{}).ok()) return true;
            router_.reset();
            std::this_thread::sleep_for(10ms);
        }
        rebind_failed_ = true;  // (Catch assertions belong to the test's thread)
        return false;
    }

    zmq::context_t context_{1};
    SecretIdentity identity_;
    std::unique_ptr<ZapHandler> zap_;
    std::optional<zmq::socket_t> router_;
    std::string endpoint_;
    std::thread thread_;
    std::atomic<bool> stop_{false};
    std::atomic<int> restarts_{0};
    std::atomic<int> answered_{0};
    std::atomic<bool> rebind_failed_{false};
};

}  // namespace

// The client used to resend right after the disconnect event, while libzmq still accepted sends
// into the dead connection's queue: about half of the resends were lost and the call waited out
// its timeout (the kill -9 upload test's flake). Twenty restarts in a row catch that nearly
// always; each call here must get its answer.
TEST_CASE("client: a resendable request survives the coordinator restarting under it, every time",
          "[net][transport][fault]") {
    RestartingServer server;
    Client client(server.client_options());
    const int calls = 20;
    for (int i = 0; i < calls; ++i) {
        INFO("call " << i);
        auto reply = client.call(PingRequest{}, {}, 10s, /*resend_after_reconnect=*/true);
        INFO(reply.status().message());
        REQUIRE(reply.ok());
        auto* pong = std::get_if<PongReply>(&reply->body);
        REQUIRE(pong != nullptr);
        CHECK(pong->peer == "clinic-a");
    }
    CHECK_FALSE(server.rebind_failed());
    CHECK(server.restarts() == calls);
    CHECK(server.answered() == calls);
}

TEST_CASE(
    "client: a request that must not be repeated reports the dropped connection, and the "
    "next request gets through",
    "[net][transport][fault]") {
    RestartingServer server;
    Client client(server.client_options());
    auto dropped = client.call(PingRequest{}, {}, 10s, /*resend_after_reconnect=*/false);
    REQUIRE_FALSE(dropped.ok());
    CHECK(dropped.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(dropped.status().message(),
               Catch::Contains("dropped while waiting for the reply to ping") &&
                   Catch::Contains("may or may not have been applied"));
    // The same client reconnects to the restarted server by itself.
    auto next = client.call(PingRequest{}, {}, 10s, /*resend_after_reconnect=*/true);
    CHECK_FALSE(server.rebind_failed());
    INFO(next.status().message());
    REQUIRE(next.ok());
    CHECK(server.restarts() == 2);
}
