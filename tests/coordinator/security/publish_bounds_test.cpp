// Bounds on what a site's publications cost the coordinator: a commit is queued only for an
// upload staged complete and only while fewer than max_queued_commits wait, and each site has a
// quota of versions and of weights bytes. Real signed bundles over real CURVE sockets on
// 127.0.0.1.
#include <catch2/catch.hpp>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <variant>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "common/util/digest.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/signed_bundles.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

// Sends `request` on `peer` without waiting for its reply.
void send(test::RawPeer& peer, const net::Request& request) {
    peer.send(net::encode_request(request));
}

// The next reply on `peer`, which must come within a minute.
net::Reply receive(test::RawPeer& peer) {
    std::vector<std::string> storage;
    std::optional<net::Reply> reply = peer.receive(storage, 60s);
    REQUIRE(reply.has_value());
    return *reply;
}

// Holds the registry thread in bundle validation until opened (also when the test fails, so the
// server can stop); then the real validation runs.
struct Gate {
    std::mutex mutex;
    std::condition_variable changed;
    bool open = false;
    int entered = 0;
    void release() {
        std::lock_guard guard(mutex);
        open = true;
        changed.notify_all();
    }
    void wait_entered(int n) {
        std::unique_lock lock(mutex);
        REQUIRE(changed.wait_for(lock, 30s, [&] { return entered >= n; }));
    }
};
struct GateOpener {
    std::shared_ptr<Gate> gate;
    ~GateOpener() { gate->release(); }
};

coord::BundleValidator gated_validator(std::shared_ptr<Gate> gate) {
    coord::BundleValidator real = coord::make_bundle_validator();
    return
        [gate, real](const std::filesystem::path& dir, const std::string& site, const auto& key) {
            {
                std::unique_lock lock(gate->mutex);
                ++gate->entered;
                gate->changed.notify_all();
                gate->changed.wait(lock, [&] { return gate->open; });
            }
            return real(dir, site, key);
        };
}

}  // namespace

TEST_CASE(
    "security: commits with random upload ids are refused on the loop and never queued, and a "
    "staged upload still commits",
    "[coordinator][security][limits]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.max_queued_commits = 1;
    };
    server.start(coord::make_bundle_validator());
    auto client = server.client(site);
    std::mt19937_64 rng(26);
    constexpr int kRandom = 200;
    for (int i = 0; i < kRandom; ++i) {
        char id[33];
        std::snprintf(id, sizeof(id), "%016llx%016llx", static_cast<unsigned long long>(rng()),
                      static_cast<unsigned long long>(rng()));
        auto refused = client.call(net::PublishCommitRequest{id}, {}, 5s, false);
        REQUIRE_FALSE(refused.ok());
        CHECK(refused.status().code() == StatusCode::kNotFound);
        CHECK_THAT(refused.status().message(), Catch::Contains(std::string("no upload ") + id));
    }
    // An upload begun but not all sent is refused too, naming what is missing.
    test::SignedBundle bundle = test::make_signed_bundle(dir, site, "stomp", 1);
    const std::string stream = bundle.manifest + bundle.signature + bundle.weights;
    auto began = client.call(
        net::PublishBeginRequest{bundle.style, bundle.manifest.size(), bundle.signature.size(),
                                 bundle.weights.size(), util::sha256_hex(stream)},
        {}, 10s, true);
    REQUIRE(began.ok());
    const std::string upload = std::get<net::UploadReply>(began->body).upload;
    auto incomplete = client.call(net::PublishCommitRequest{upload}, {}, 5s, false);
    REQUIRE_FALSE(incomplete.ok());
    CHECK_THAT(incomplete.status().message(), Catch::Contains("is incomplete: 0 of"));
    // None of them took the one place in the queue: a whole upload commits.
    auto published = test::publish_bundle(server, site, bundle);
    REQUIRE(published.ok());
    CHECK(published->receipt.version == 1);
    REQUIRE(server.stop().ok());
}

TEST_CASE(
    "security: beyond max_queued_commits a publish commit is refused as busy, and commits once "
    "the registry has room",
    "[coordinator][security][limits]") {
    test::TempDir dir;
    test::ServerFixture server;
    std::vector<test::Peer> sites;
    for (const char* name : {"clinic-a", "clinic-b", "clinic-c"}) {
        sites.push_back(server.add_peer(name, coord::Role::kSite));
    }
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.max_queued_commits = 1;
    };
    auto gate = std::make_shared<Gate>();
    server.start(gated_validator(gate));
    GateOpener opener{gate};
    std::vector<std::string> uploads;
    for (size_t i = 0; i < sites.size(); ++i) {
        uploads.push_back(test::stage_upload(
            server, sites[i],
            test::make_signed_bundle(dir, sites[i], "style-" + std::to_string(i), i + 1)));
    }
    // clinic-a's commit holds the registry thread; clinic-b's waits in the queue (its ping,
    // answered after it on the same connection, says it was handled: the commit's own reply
    // comes only once committed).
    test::RawPeer a(sites[0], server);
    send(a, {1, net::PublishCommitRequest{uploads[0]}, {}});
    gate->wait_entered(1);
    test::RawPeer b(sites[1], server);
    send(b, {2, net::PublishCommitRequest{uploads[1]}, {}});
    send(b, {3, net::PingRequest{}, {}});
    REQUIRE(std::holds_alternative<net::PongReply>(receive(b).body));
    // The queue is full: clinic-c is refused with the bound's name, and its upload stays staged.
    auto c = server.client(sites[2]);
    auto busy = c.call(net::PublishCommitRequest{uploads[2]}, {}, 10s, false);
    REQUIRE_FALSE(busy.ok());
    CHECK(busy.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(busy.status().message(), Catch::Contains("max_queued_commits = 1"));
    // Once the registry thread moves on, both queued commits are accepted.
    gate->release();
    CHECK(std::holds_alternative<net::ReceiptReply>(receive(a).body));
    CHECK(std::holds_alternative<net::ReceiptReply>(receive(b).body));
    auto committed = c.call(net::PublishCommitRequest{uploads[2]}, {}, 60s, false);
    REQUIRE(committed.ok());
    CHECK(std::holds_alternative<net::ReceiptReply>(committed->body));
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: a site over its version or byte quota is refused with the quota's name",
          "[coordinator][security][limits]") {
    test::TempDir dir;
    SECTION("max_versions_per_site") {
        test::ServerFixture server;
        auto site = server.add_peer("clinic-a", coord::Role::kSite);
        auto other = server.add_peer("clinic-b", coord::Role::kSite);
        server.start_options = [](coord::ServerOptions& options) {
            options.limits.max_versions_per_site = 2;
        };
        server.start(coord::make_bundle_validator());
        REQUIRE(test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1))
                    .ok());
        REQUIRE(test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 2))
                    .ok());
        auto third =
            test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "proud", 3));
        REQUIRE_FALSE(third.ok());
        CHECK(third.status().code() == StatusCode::kPermissionDenied);
        CHECK_THAT(third.status().message(), Catch::Contains("has 2 versions") &&
                                                 Catch::Contains("max_versions_per_site = 2"));
        // The quota is the site's own: another site still publishes.
        REQUIRE(test::publish_bundle(server, other, test::make_signed_bundle(dir, other, "walk", 4))
                    .ok());
        REQUIRE(server.stop().ok());
    }
    SECTION("max_bytes_per_site") {
        test::ServerFixture server;
        auto site = server.add_peer("clinic-a", coord::Role::kSite);
        test::SignedBundle first = test::make_signed_bundle(dir, site, "stomp", 1);
        const uint64_t quota = first.weights.size() * 3 / 2;  // one bundle fits, two do not
        server.start_options = [quota](coord::ServerOptions& options) {
            options.limits.max_bytes_per_site = quota;
        };
        server.start(coord::make_bundle_validator());
        REQUIRE(test::publish_bundle(server, site, first).ok());
        auto second =
            test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 2));
        REQUIRE_FALSE(second.ok());
        CHECK(second.status().code() == StatusCode::kPermissionDenied);
        CHECK_THAT(second.status().message(),
                   Catch::Contains("max_bytes_per_site = " + std::to_string(quota)));
        REQUIRE(server.stop().ok());
    }
}
