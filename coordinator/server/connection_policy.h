#pragma once

#include <chrono>
#include <functional>
#include <map>
#include <string>
#include <zmq.hpp>

#include "common/net/transport.h"
#include "common/util/clock.h"
#include "common/util/status.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/connection_ledger.h"
#include "coordinator/server/limits.h"
#include "coordinator/server/rate_limiter.h"
#include "coordinator/server/refusal_tally.h"
#include "coordinator/store/sites.h"

// Policing of the server's connections, below the level of requests: who may finish a
// handshake (ZAP admission against the allowlist and max_connections_per_key, refusals summed
// into one record per refusal_summary_interval), which connection a message came on (the
// ROUTER's monitor events), and which connections go: a refusal's connection once the refusal
// had time to leave, a connection silent past first_message_timeout, one holding more than
// max_unread_bytes of a message still arriving (or all together over max_unread_bytes_total),
// and every connection of a key revoked since; and how fast a key may send (its token bucket,
// rate_limit_per_second and rate_limit_burst).
//
// A new per-peer or per-connection rule goes here. Threading: admit() runs on the ZAP thread,
// everything else on the server's loop thread.
namespace sb::coord {

class ConnectionPolicy {
public:
    // `on_closed(fd)` is called on the loop thread when connection `fd` went away (or its
    // descriptor was reused), so the server can cancel what ran for it. Every interval and
    // timeout is read from `clock`.
    ConnectionPolicy(const ServerLimits& limits, ReloadingFile<SiteList>& sites,
                     AuditRecorder& audit, std::function<void(int fd)> on_closed,
                     const util::Clock& clock);

    // ---- the ZAP thread ----
    // Admits a registered, non-revoked key under max_connections_per_key; counts a refusal.
    net::ZapDecision admit(const net::ZapRequest& request);

    // ---- the loop thread ----
    // Starts reading the ROUTER's connection events (accepted, disconnected); `router` must
    // outlive unwatch(), which must come before the context ends.
    Status watch(zmq::context_t& context, zmq::socket_t& router);
    // The socket the events arrive on, to poll.
    zmq::socket_t& events() { return monitor_; }
    // Stops reading them (before the ROUTER closes; again is a no-op).
    void unwatch(zmq::socket_t& router);
    // Reads every connection event waiting: an accepted connection starts its first-message
    // clock, a closed one is forgotten (on_closed).
    void read_events();

    // A whole message was handed over: counts its bytes against its connection (reading the
    // connection events first when its connection is not known yet).
    void delivered(const net::InboundMessage& message);
    // Counts connection `fd` among `peer`'s (matching its handshake's admission); refuses, and
    // drops, one beyond max_connections_per_key.
    Status admit_connection(const std::string& peer, int fd);
    // Takes one message from `peer`'s token bucket; Unavailable ("rate limited", naming the
    // limits and when to retry) when it is empty. Transfer workers are not asked.
    Status admit_message(const std::string& peer);
    // Shuts connection `fd` down `after` from now (`after` is long enough for a refusal queued
    // just before to leave, short enough to matter).
    void schedule_drop(int fd, std::chrono::milliseconds after = std::chrono::milliseconds(200));

    // Shuts down connections whose time came, connections that delivered no message within
    // first_message_timeout, and every connection of a key revoked since.
    void sweep();
    // Shuts down every connection that has sent more than max_unread_bytes libzmq has not
    // handed over: a message larger than any we accept, still arriving. libzmq delivers a
    // multipart message only once complete and bounds only its frames, so without this one
    // message of many frames is buffered whole before the server sees any of it.
    void bound_unread();
    // A connection had part of a message buffered at the last bound_unread(): the loop should
    // look again soon.
    bool message_arriving() const { return message_arriving_; }

    // Writes the summary of refused handshakes when the interval has passed (or
    // `final_summary`, at shutdown) and there were any.
    void summarize_refusals(bool final_summary);

private:
    void connection_closed(int fd);

    const ServerLimits& limits_;
    ReloadingFile<SiteList>& sites_;
    AuditRecorder& audit_;
    std::function<void(int fd)> on_closed_;
    const util::Clock& clock_;
    zmq::socket_t monitor_;

    // Every registered key's connections, from its handshake on (max_connections_per_key;
    // shared by the ZAP thread and the loop thread, connection_ledger.h).
    ConnectionLedger ledger_;
    RefusalTally refusals_;  // refused handshakes since the last summary record
    KeyRateLimiter rates_;   // every key's token bucket
    util::Clock::time_point last_refusal_summary_ = clock_.now();

    // Accepted connections that have delivered no message yet, by descriptor: no earlier than
    // when they were accepted (and so than their ZAP admission; see read_events). Closed
    // first_message_timeout after it.
    std::map<int, util::Clock::time_point> silent_since_;
    // When the monitor was last found empty: every event read later was sent after it.
    util::Clock::time_point monitor_drained_at_ = clock_.now();
    // Bytes every accepted connection has had handed over as whole messages (frames and their
    // CURVE framing), by descriptor, to tell how much of a message still arriving libzmq holds
    // (ServerLimits::max_unread_bytes). From the ACCEPTED event to the DISCONNECTED one.
    std::map<int, uint64_t> delivered_bytes_;
    bool message_arriving_ = false;     // a connection had part of a message buffered at last look
    bool unread_unmeasurable_ = false;  // a message without its descriptor: the bound is off
    // Connections to shut down once their refusal had time to go out: fd -> when.
    std::map<int, util::Clock::time_point> pending_drops_;
    util::Clock::time_point last_revocation_sweep_;
};

}  // namespace sb::coord
