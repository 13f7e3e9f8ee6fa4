// The coordinator's server over real CURVE sockets on 127.0.0.1: who gets in, what is refused,
// and that the audit log records every message.
#include <catch2/catch.hpp>
#include <random>
#include <string>
#include <vector>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/util/digest.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/server_fixture.h"

using namespace sb;
using namespace std::chrono_literals;

TEST_CASE("server: a registered site is admitted and learns its identity from the coordinator",
          "[coordinator][federation][net]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    auto client = server.client(site);
    auto pong = client.ping();
    REQUIRE(pong.ok());
    CHECK(pong->peer == "clinic-a");
    CHECK(pong->role == "site");
    REQUIRE(server.stop().ok());
    // A ping changes nothing: it is counted, and the count written in one "requests" record
    // (at shutdown, the interval not having passed).
    auto records = test::audit_records(server.store());
    REQUIRE(!records.empty());
    CHECK(records.back().entry.kind == "requests");
    CHECK(records.back().entry.peer == "clinic-a");
    CHECK(records.back().entry.decision == "recorded");
    CHECK(records.back().entry.detail.at("accepted").as_object().at("ping").as_int() == 1);
}

TEST_CASE("server: an unregistered key never reaches the application",
          "[coordinator][federation][net][fault]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto stranger = server.stranger();
    server.start();
    auto client = server.client(stranger);
    auto pong = client.ping();
    REQUIRE_FALSE(pong.ok());
    CHECK(pong.status().code() == StatusCode::kPermissionDenied);
    CHECK_THAT(pong.status().message(), Catch::Contains("refused this key"));

    // A raw socket that keeps sending gets no reply at all: its messages are never delivered.
    test::RawPeer raw(stranger, server);
    raw.send(net::encode_request({1, net::PingRequest{}, {}}));
    std::vector<std::string> storage;
    CHECK_FALSE(raw.receive(storage, 1000ms).has_value());

    // The registered site still works.
    auto ok = server.client(site).ping();
    REQUIRE(ok.ok());
    REQUIRE(server.stop().ok());

    // The only trace of the stranger is the refused connection: no message record.
    std::string stranger_key = stranger.identity.public_identity.curve_public;
    int connects = 0;
    for (const auto& r : test::audit_records(server.store())) {
        if (r.entry.kind == "connect") {
            ++connects;
            CHECK(r.entry.decision == "refused");
            CHECK(r.entry.peer == "unauthenticated");
            const json::Array& keys = r.entry.detail.at("keys").as_array();
            REQUIRE(keys.size() == 1);
            CHECK(keys[0].as_string() == stranger_key);
            CHECK(r.entry.detail.at("reasons").as_object().at("key is not registered").as_int() >=
                  1);
            CHECK(r.entry.detail.at("addresses").as_object().at("127.0.0.1").as_int() >= 1);
        } else {
            CHECK(r.entry.peer != "unauthenticated");
        }
    }
    CHECK(connects == 1);  // one summary per interval (and at shutdown), however often it retried
}

TEST_CASE("server: a revoked site is refused on its open connection and cannot reconnect",
          "[coordinator][federation][net][fault]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    auto client = server.client(site);
    REQUIRE(client.ping().ok());
    REQUIRE(coord::revoke_site(coord::StorePaths{server.store()}.sites(), "clinic-a").ok());

    auto again = client.call(net::ListModelsRequest{}, {}, 5000ms, false);
    REQUIRE_FALSE(again.ok());
    CHECK(again.status().code() == StatusCode::kPermissionDenied);
    CHECK_THAT(again.status().message(), Catch::Contains("revoked"));

    auto fresh = server.client(site).ping();
    REQUIRE_FALSE(fresh.ok());
    CHECK(fresh.status().code() == StatusCode::kPermissionDenied);
    REQUIRE(server.stop().ok());

    auto records = test::audit_records(server.store());
    bool refused_listing = false;
    for (const auto& r : records) {
        if (r.entry.kind == "list-models" && r.entry.decision == "refused") {
            refused_listing = true;
            CHECK_THAT(r.entry.reason, Catch::Contains("revoked"));
        }
    }
    CHECK(refused_listing);
}

TEST_CASE("server: each role may do only its own requests", "[coordinator][federation][net]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    server.start();

    auto client = server.client(viewer);
    net::PublishBeginRequest begin;
    begin.style = "walk";
    begin.manifest_bytes = 100;
    begin.weights_bytes = 100;
    begin.sha256 = std::string(64, 'a');
    auto refused = client.call(begin, {}, 5000ms, false);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("needs the role site"));

    auto site_client = server.client(site);
    net::TransferRequest transfer;
    transfer.from_style = std::string("neutral");
    transfer.to_style = std::string("proud");
    auto refused_transfer = site_client.call(transfer, "HIERARCHY", 5000ms, false);
    REQUIRE_FALSE(refused_transfer.ok());
    CHECK_THAT(refused_transfer.status().message(), Catch::Contains("needs the role client"));

    // A client asking for styles that do not exist is told so.
    auto missing = client.call(transfer, "HIERARCHY", 5000ms, false);
    REQUIRE_FALSE(missing.ok());
    CHECK(missing.status().code() == StatusCode::kNotFound);
    REQUIRE(server.stop().ok());
}

TEST_CASE("server: a burst of malformed or oversized messages leaves it serving",
          "[coordinator][federation][net][fault]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    test::RawPeer raw(site, server);
    std::mt19937 rng(7);
    std::string ping = net::encode_request({1, net::PingRequest{}, {}})[0];
    std::vector<std::vector<std::string>> shapes = {
        {"not json at all"},
        {R"({"v":1,"kind":"ping","id":3,"extra":"free text"})"},
        {R"({"v":99,"kind":"ping","id":4})"},
        {R"({"v":1,"kind":"publish-chunk","id":5,"upload":"../../../etc/passwd","offset":0})", "x"},
        {ping, "unexpected payload"},
        {ping, "a", "b", "c", "d"},                     // too many frames
        {std::string(net::kMaxHeaderBytes + 10, '{')},  // header too large
        {R"({"v":1,"kind":"publish-commit","id":6,"upload":"0123456789abcdef0123456789abcdef"})"},
        {""},
    };
    // (The end-to-end test sends a thousand to the `serve` process; here 300 cover every shape.)
    const int total = 300;
    int answered = 0;
    std::vector<std::string> storage;
    for (int i = 0; i < total; ++i) {
        std::vector<std::string> frames = shapes[static_cast<size_t>(i) % shapes.size()];
        if (i % 150 == 3) {
            frames = {ping, std::string(net::kMaxPayloadBytes, 'p')};  // at the limit, wrong kind
        } else if (i % 150 == 5) {
            frames = {ping, std::string(net::kMaxPayloadBytes + 1, 'p')};  // one byte over
        } else if (i % 7 == 0) {
            // Random bytes in the header.
            std::string junk(1 + rng() % 300, '\0');
            for (char& c : junk) c = static_cast<char>(rng());
            frames = {junk};
        }
        raw.send(frames);
        // Keep at most 16 replies outstanding (half the high-water mark of 32): a peer that does
        // not read its replies loses them (the server never blocks on a slow reader). So wait
        // for replies, however slow the machine, until fewer are outstanding; the minute is
        // only a guard against a server that stopped answering.
        while (raw.receive(storage, i + 1 - answered >= 16 ? 60000ms : 0ms)) ++answered;
    }
    // Every malformed message gets an error reply.
    while (answered < total) {
        auto reply = raw.receive(storage, 60000ms);
        if (!reply) break;
        CHECK(std::holds_alternative<net::ErrorReply>(reply->body));
        ++answered;
    }
    CHECK(answered == total);

    // A valid request after them succeeds.
    auto pong = server.client(site).ping();
    REQUIRE(pong.ok());
    CHECK(pong->peer == "clinic-a");
    REQUIRE(server.stop().ok());

    // Each refusal is on record: those over the size limits and the commit one by one, the
    // malformed (and any refused as rate limited) counted in the site's "requests" summary.
    int64_t refused = 0;
    for (const auto& r : test::audit_records(server.store())) {
        if (r.entry.peer != "clinic-a") continue;
        if (r.entry.decision == "refused") ++refused;
        if (r.entry.kind != "requests") continue;
        for (const char* outcome : {"refused", "rate_limited"}) {
            for (const auto& [kind, count] : r.entry.detail.at(outcome).as_object()) {
                refused += count.as_int();
            }
        }
    }
    CHECK(refused == total);
    // Nothing was stored.
    CHECK(std::filesystem::is_empty(coord::StorePaths{server.store()}.models()));
    CHECK(std::filesystem::is_empty(coord::StorePaths{server.store()}.uploads()));
}

TEST_CASE("server: a frame over ZMQ_MAXMSGSIZE drops only that connection",
          "[coordinator][federation][net][fault]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    {
        test::RawPeer raw(site, server);
        raw.send({net::encode_request({1, net::PingRequest{}, {}})[0],
                  std::string(net::kSocketMaxMessageSize + 1, 'x')});
        std::vector<std::string> storage;
        CHECK_FALSE(raw.receive(storage, 1000ms).has_value());
    }
    auto pong = server.client(site).ping();
    REQUIRE(pong.ok());
    REQUIRE(server.stop().ok());
}

TEST_CASE("server: the ZAP handler must be in place before serving",
          "[coordinator][federation][net]") {
    zmq::context_t context(1);
    zmq::socket_t squatter(context, zmq::socket_type::rep);
    squatter.set(zmq::sockopt::linger, 0);
    squatter.bind(net::kZapEndpoint);
    auto handler = net::ZapHandler::start(context, [](const net::ZapRequest&) {
        return net::ZapDecision{true, "anyone", ""};
    });
    REQUIRE_FALSE(handler.ok());
    CHECK_THAT(handler.status().message(), Catch::Contains("refusing to serve"));
}

TEST_CASE("server: a second server on the same store is refused", "[coordinator][federation]") {
    test::ServerFixture server;
    server.start();
    coord::ServerOptions options;
    options.store = server.store();
    options.bind = "tcp://127.0.0.1:*";
    auto second = coord::Server::open(options, {}, {});
    REQUIRE_FALSE(second.ok());
    CHECK_THAT(second.status().message(), Catch::Contains("another `coordinator serve`"));
    REQUIRE(server.stop().ok());
}

TEST_CASE("server: a client that cannot reach the coordinator gets a clear timeout",
          "[coordinator][federation][net]") {
    auto identity = net::generate_identity();
    auto coordinator = net::generate_identity();
    REQUIRE(identity.ok());
    REQUIRE(coordinator.ok());
    net::ClientOptions options;
    options.endpoint = "tcp://127.0.0.1:9";  // discard port: nothing listens
    options.identity = *identity;
    options.coordinator_curve_public = coordinator->public_identity.curve_public;
    options.connect_timeout = 1500ms;
    net::Client client(options);
    auto pong = client.ping();
    REQUIRE_FALSE(pong.ok());
    CHECK(pong.status().code() == StatusCode::kTimeout);
    CHECK_THAT(pong.status().message(),
               Catch::Contains("coordinator at tcp://127.0.0.1:9 did not answer within 1.5 s") &&
                   Catch::Contains("is it running?"));
}

TEST_CASE("server: a wrong --coordinator-key is named in the timeout",
          "[coordinator][federation][net]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    auto impostor = net::generate_identity();
    REQUIRE(impostor.ok());
    net::ClientOptions options;
    options.endpoint = server.endpoint();
    options.identity = site.identity;
    options.coordinator_curve_public = impostor->public_identity.curve_public;
    options.connect_timeout = 1500ms;
    net::Client client(options);
    auto pong = client.ping();
    REQUIRE_FALSE(pong.ok());
    CHECK(pong.status().code() == StatusCode::kTimeout);
    CHECK_THAT(pong.status().message(), Catch::Contains("--coordinator-key"));
    REQUIRE(server.stop().ok());
}
