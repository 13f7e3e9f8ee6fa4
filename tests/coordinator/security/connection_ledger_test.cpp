// ConnectionLedger without sockets: a key's count from its admitted handshakes on, matched to
// descriptors by its connections' first messages, and expired admissions.
#include "coordinator/server/connection_ledger.h"

#include <catch2/catch.hpp>

using namespace sb;
using namespace std::chrono_literals;
using Clock = coord::ConnectionLedger::Clock;

TEST_CASE("connection ledger: handshakes count before any message, up to the limit",
          "[coordinator][security][unit]") {
    coord::ConnectionLedger ledger(2);
    const auto t0 = Clock::now();
    CHECK(ledger.admit("clinic-a", t0));
    CHECK(ledger.admit("clinic-a", t0 + 1ms));
    CHECK_FALSE(ledger.admit("clinic-a", t0 + 2ms));  // two silent connections hold both
    CHECK(ledger.admit("clinic-b", t0 + 2ms));        // per key
    // A first message matches an admission: the count stays.
    REQUIRE(ledger.delivered("clinic-a", 7).ok());
    REQUIRE(ledger.delivered("clinic-a", 7).ok());  // later messages of the same connection
    CHECK(ledger.count("clinic-a") == 2);
    CHECK(ledger.key_of(7) == std::optional<std::string>("clinic-a"));
    CHECK_FALSE(ledger.admit("clinic-a", t0 + 3ms));
    // A known connection that closes frees its place at once.
    ledger.closed(7);
    CHECK(ledger.count("clinic-a") == 1);
    CHECK(ledger.admit("clinic-a", t0 + 4ms));
}

TEST_CASE("connection ledger: an admission whose connection never sent expires, no sooner",
          "[coordinator][security][unit]") {
    coord::ConnectionLedger ledger(1);
    const auto t0 = Clock::now();
    REQUIRE(ledger.admit("clinic-a", t0));
    ledger.expire_admissions(t0);  // not older than the instant: kept
    CHECK_FALSE(ledger.admit("clinic-a", t0 + 1ms));
    ledger.expire_admissions(t0 + 1ms);
    CHECK(ledger.count("clinic-a") == 0);
    CHECK(ledger.admit("clinic-a", t0 + 2ms));
}

TEST_CASE(
    "connection ledger: a first message without an admission left counts only below the "
    "limit",
    "[coordinator][security][unit]") {
    coord::ConnectionLedger ledger(1);
    const auto t0 = Clock::now();
    REQUIRE(ledger.admit("clinic-a", t0));
    REQUIRE(ledger.delivered("clinic-a", 3).ok());
    // A second connection whose admission expired before its message was read.
    Status extra = ledger.delivered("clinic-a", 4);
    REQUIRE_FALSE(extra.ok());
    CHECK(extra.code() == StatusCode::kUnavailable);
    CHECK_THAT(extra.message(), Catch::Contains("max_connections_per_key = 1"));
    CHECK_FALSE(ledger.key_of(4).has_value());
    // A descriptor reused by another key's connection belongs to that key from then on.
    REQUIRE(ledger.admit("clinic-b", t0));
    REQUIRE(ledger.delivered("clinic-b", 3).ok());
    CHECK(ledger.key_of(3) == std::optional<std::string>("clinic-b"));
    CHECK(ledger.count("clinic-a") == 0);
}
