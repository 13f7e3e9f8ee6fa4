// Bounds on what a registered peer's requests cost the coordinator: each key's token bucket,
// and the requests that change nothing counted into one audit record per key per interval
// instead of one fsynced record each. Over real CURVE sockets on 127.0.0.1.
#include <catch2/catch.hpp>
#include <chrono>
#include <string>
#include <variant>
#include <vector>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "coordinator/server/rate_limiter.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/server_fixture.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

int64_t count_of(const audit::Record& r, const char* outcome, const char* kind) {
    const json::Object& counts = r.entry.detail.at(outcome).as_object();
    auto it = counts.find(kind);
    return it == counts.end() ? 0 : it->second.as_int();
}

}  // namespace

TEST_CASE("rate limiter: a key may send its burst at once, then at its rate",
          "[coordinator][security][unit]") {
    coord::KeyRateLimiter limiter(/*per_second=*/10.0, /*burst=*/5);
    const auto t0 = std::chrono::steady_clock::time_point(std::chrono::hours(1));
    for (int i = 0; i < 5; ++i) CHECK(limiter.take("clinic-a", t0));
    CHECK_FALSE(limiter.take("clinic-a", t0));
    CHECK(limiter.wait("clinic-a", t0) == 100ms);  // one token at 10 per second
    CHECK(limiter.take("viewer", t0));             // another key has its own bucket
    CHECK_FALSE(limiter.take("clinic-a", t0 + 99ms));
    CHECK(limiter.take("clinic-a", t0 + 100ms));
    CHECK_FALSE(limiter.take("clinic-a", t0 + 100ms));
    // A long pause refills no more than the burst.
    const auto later = t0 + 1h;
    for (int i = 0; i < 5; ++i) CHECK(limiter.take("clinic-a", later));
    CHECK_FALSE(limiter.take("clinic-a", later));
}

TEST_CASE("rate limiter: its memory is bounded by forgetting full buckets, never others",
          "[coordinator][security][unit]") {
    coord::KeyRateLimiter limiter(/*per_second=*/1.0, /*burst=*/2, /*max_keys=*/2);
    const auto t0 = std::chrono::steady_clock::time_point(std::chrono::hours(1));
    REQUIRE(limiter.take("a", t0));
    REQUIRE(limiter.take("a", t0));
    REQUIRE(limiter.take("b", t0));
    // Neither held bucket is full: a third key is added and "a" stays empty.
    CHECK(limiter.take("c", t0));
    CHECK(limiter.keys() == 3);
    CHECK_FALSE(limiter.take("a", t0));
    // Once they have refilled, a new key makes room by forgetting them.
    CHECK(limiter.take("d", t0 + 10s));
    CHECK(limiter.keys() == 1);
    CHECK(limiter.take("a", t0 + 10s));
}

TEST_CASE(
    "security: a flood of pings from one key is rate limited and costs one audit record, while "
    "another peer is served",
    "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto flooder = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    constexpr double kRate = 50.0;  // per second
    constexpr int kBurst = 200;
    server.start_options = [&](coord::ServerOptions& options) {
        options.limits.rate_limit_per_second = kRate;
        options.limits.rate_limit_burst = kBurst;
    };
    server.start();
    const size_t records_before = test::audit_records(server.store()).size();

    test::RawPeer raw(flooder, server);
    std::vector<std::string> storage;
    auto other = server.client(viewer);
    const std::string ping = net::encode_request({1, net::PingRequest{}, {}})[0];
    constexpr int kPings = 6000;
    int pongs = 0;
    int limited = 0;
    int answered = 0;
    int other_pings = 0;
    std::string limited_message;
    auto take_reply = [&](std::chrono::milliseconds wait) {
        std::optional<net::Reply> reply = raw.receive(storage, wait);
        if (!reply) return false;
        ++answered;
        if (std::holds_alternative<net::PongReply>(reply->body)) {
            ++pongs;
        } else {
            REQUIRE(std::holds_alternative<net::ErrorReply>(reply->body));
            ++limited;
            limited_message = std::get<net::ErrorReply>(reply->body).message;
        }
        return true;
    };
    const auto started = std::chrono::steady_clock::now();
    for (int i = 0; i < kPings; ++i) {
        raw.send({ping});
        // At most 16 replies outstanding: a peer that does not read loses its replies.
        while (take_reply(i - answered >= 16 ? 5000ms : 0ms)) {
        }
        if (i % 500 == 0) {
            // The other peer is answered in the middle of the flood.
            auto pong = other.ping();
            REQUIRE(pong.ok());
            CHECK(pong->peer == "viewer");
            ++other_pings;
        }
    }
    while (answered < kPings && take_reply(5000ms)) {
    }
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    REQUIRE(answered == kPings);
    // The bucket passed its burst and its rate over the time the flood took, no more.
    INFO("pongs " << pongs << ", rate limited " << limited << " in " << elapsed << " s");
    CHECK(pongs >= kBurst);
    CHECK(pongs <= kBurst + static_cast<int>(kRate * elapsed) + 1);
    REQUIRE(limited > 0);
    CHECK_THAT(limited_message,
               Catch::Contains("rate limited") && Catch::Contains("rate_limit_per_second = 50"));
    REQUIRE(server.stop().ok());

    // One "requests" record per key (the interval of 60 s did not pass, or once if it did),
    // each counting exactly what its key was answered.
    int64_t flood_records = 0;
    int64_t counted_pongs = 0;
    int64_t counted_limited = 0;
    int64_t counted_other = 0;
    const std::vector<audit::Record> after = test::audit_records(server.store());
    for (size_t i = records_before; i < after.size(); ++i) {
        const audit::Record& r = after[i];
        REQUIRE(r.entry.kind == "requests");
        CHECK(r.entry.decision == "recorded");
        if (r.entry.peer == "clinic-a") {
            ++flood_records;
            counted_pongs += count_of(r, "accepted", "ping");
            counted_limited += count_of(r, "rate_limited", "ping");
        } else {
            CHECK(r.entry.peer == "viewer");
            counted_other += count_of(r, "accepted", "ping");
        }
    }
    CHECK(flood_records >= 1);
    CHECK(flood_records <= 1 + static_cast<int64_t>(elapsed / 60.0));
    CHECK(counted_pongs == pongs);
    CHECK(counted_limited == limited);
    CHECK(counted_other == other_pings);
}
