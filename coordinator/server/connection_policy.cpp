#include "coordinator/server/connection_policy.h"

#include <spdlog/spdlog.h>
#include <zmq.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>
#include <utility>
#include <vector>

#include "common/net/identity.h"

namespace sb::coord {

namespace {

// A connection with more than this received and not handed over has a message arriving: the
// loop then looks more often (message_arriving; max_unread_bytes).
constexpr uint64_t kArrivingBytes = 1u << 20;

constexpr const char* kMonitorEndpoint = "inproc://sb-server-router-monitor";

// A limit as written in its field: "100", "0.5".
std::string limit_text(double value) {
    char text[32];
    std::snprintf(text, sizeof(text), "%g", value);
    return text;
}

}  // namespace

ConnectionPolicy::ConnectionPolicy(const ServerLimits& limits, ReloadingFile<SiteList>& sites,
                                   AuditRecorder& audit, std::function<void(int fd)> on_closed,
                                   const util::Clock& clock)
    : limits_(limits),
      sites_(sites),
      audit_(audit),
      on_closed_(std::move(on_closed)),
      clock_(clock),
      ledger_(limits.max_connections_per_key),
      rates_(limits.rate_limit_per_second, limits.rate_limit_burst) {}

net::ZapDecision ConnectionPolicy::admit(const net::ZapRequest& request) {
    std::string key = net::curve_key_z85(request.curve_public);
    Result<SiteList> list = sites_.get();
    net::ZapDecision decision;
    if (!list.ok()) {
        decision.reason = "allowlist unreadable";
    } else if (const SiteEntry* entry = list->find_curve(key); entry == nullptr) {
        decision.reason = "key is not registered";
    } else if (entry->revoked) {
        decision.reason = "key is revoked";
    } else if (!ledger_.admit(entry->name, clock_.now())) {
        // Counted from the handshake on, so connections that never send count too.
        decision.temporary = true;
        decision.reason = "max_connections_per_key";
    } else {
        decision.allow = true;
        decision.user_id = entry->name;
        return decision;
    }
    // Counted in memory only: a flood of fresh keys must not cost a record (and an fsync on
    // this thread) per handshake. summarize_refusals() writes one record per interval.
    refusals_.add(request.address, decision.reason, key);
    return decision;
}

void ConnectionPolicy::summarize_refusals(bool final_summary) {
    auto now = clock_.now();
    if (!final_summary && now - last_refusal_summary_ < limits_.refusal_summary_interval) {
        return;
    }
    double seconds = std::chrono::duration<double>(now - last_refusal_summary_).count();
    last_refusal_summary_ = now;
    std::optional<RefusalSummary> summary = refusals_.take();
    if (!summary) return;
    json::Object detail = summary->to_detail();
    detail["interval_s"] = std::round(seconds * 10.0) / 10.0;
    std::string reason =
        std::to_string(summary->total) + " handshake(s) refused from " +
        std::to_string(summary->by_address.size() + (summary->other_addresses > 0 ? 1 : 0)) +
        " address(es) in " + std::to_string(std::lround(seconds)) + " s";
    (void)audit_.record("", "connect", 0, "", "refused", reason, std::move(detail));
    spdlog::warn("ZAP: {}", reason);
}

Status ConnectionPolicy::watch(zmq::context_t& context, zmq::socket_t& router) {
    if (zmq_socket_monitor(router.handle(), kMonitorEndpoint,
                           ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED) != 0) {
        return Status::internal(std::string("cannot monitor the router: ") +
                                zmq_strerror(zmq_errno()));
    }
    monitor_ = zmq::socket_t(context, zmq::socket_type::pair);
    monitor_.set(zmq::sockopt::linger, 0);
    monitor_.connect(kMonitorEndpoint);
    return {};
}

void ConnectionPolicy::unwatch(zmq::socket_t& router) {
    if (monitor_.handle() == nullptr) return;  // not watching, or unwatched already
    zmq_socket_monitor(router.handle(), nullptr, 0);
    monitor_.close();
}

void ConnectionPolicy::read_events() {
    // Every event read now was sent after the monitor was last found empty; a connection's
    // ACCEPTED event is sent before its handshake starts, so before ZAP admits it.
    const auto sent_after = monitor_drained_at_;
    while (true) {
        zmq::message_t event_frame;
        const auto looked_at = clock_.now();
        if (!monitor_.recv(event_frame, zmq::recv_flags::dontwait)) {
            monitor_drained_at_ = looked_at;
            return;
        }
        if (event_frame.more()) {
            zmq::message_t address_frame;
            (void)monitor_.recv(address_frame, zmq::recv_flags::dontwait);
        }
        if (event_frame.size() < 6) continue;
        uint16_t event = 0;
        uint32_t fd = 0;
        std::memcpy(&event, event_frame.data(), 2);
        std::memcpy(&fd, static_cast<const char*>(event_frame.data()) + 2, 4);
        // An accepted descriptor is new: whatever was known under that number is gone.
        if (event == ZMQ_EVENT_ACCEPTED || event == ZMQ_EVENT_DISCONNECTED) {
            connection_closed(static_cast<int>(fd));
        }
        if (event == ZMQ_EVENT_ACCEPTED) {
            delivered_bytes_[static_cast<int>(fd)] = 0;
            silent_since_[static_cast<int>(fd)] = sent_after;
        }
    }
}

void ConnectionPolicy::schedule_drop(int fd, std::chrono::milliseconds after) {
    if (fd < 0) return;
    pending_drops_.emplace(fd, clock_.now() + after);
}

Status ConnectionPolicy::admit_message(const std::string& peer) {
    const auto now = clock_.now();
    if (rates_.take(peer, now)) return {};
    return Status::unavailable(
        "rate limited: '" + peer + "' sent more than rate_limit_burst = " +
        std::to_string(limits_.rate_limit_burst) + " messages at once or rate_limit_per_second = " +
        limit_text(limits_.rate_limit_per_second) + " on average; retry in " +
        std::to_string(std::max<int64_t>(1, rates_.wait(peer, now).count())) + " ms");
}

Status ConnectionPolicy::admit_connection(const std::string& peer, int fd) {
    if (fd < 0) return {};
    Status counted = ledger_.delivered(peer, fd);
    if (!counted.ok()) {
        schedule_drop(fd);
        return counted;
    }
    silent_since_.erase(fd);
    return {};
}

// A connection went away: forget it, and let the server cancel its client's transfers (a
// running one stops at its next diffusion step, a queued one never starts).
void ConnectionPolicy::connection_closed(int fd) {
    ledger_.closed(fd);
    silent_since_.erase(fd);
    delivered_bytes_.erase(fd);
    pending_drops_.erase(fd);
    on_closed_(fd);
}

void ConnectionPolicy::delivered(const net::InboundMessage& message) {
    // A connection's ACCEPTED event was sent long before its first message could be; read it
    // now if it came after the last look.
    if (message.source_fd >= 0 && delivered_bytes_.count(message.source_fd) == 0) read_events();
    if (message.source_fd < 0) {
        if (!unread_unmeasurable_) {
            spdlog::warn(
                "a message came without its connection's descriptor; the bound "
                "max_unread_bytes is not enforced from now on");
        }
        unread_unmeasurable_ = true;
        return;
    }
    auto known = delivered_bytes_.find(message.source_fd);
    if (known == delivered_bytes_.end()) return;
    known->second += message.total_bytes + message.frame_count * net::kCurveFrameOverhead;
}

void ConnectionPolicy::bound_unread() {
    message_arriving_ = false;
    if (unread_unmeasurable_) return;
    std::vector<std::pair<uint64_t, int>> unread_by_fd;  // unread bytes, descriptor
    uint64_t total = 0;
    for (const auto& [fd, delivered] : delivered_bytes_) {
        std::optional<uint64_t> received = net::tcp_bytes_received(fd);
        if (!received) continue;
        const uint64_t accounted = delivered + net::kCurveHandshakeBytes;
        const uint64_t unread = *received > accounted ? *received - accounted : 0;
        if (unread > kArrivingBytes) message_arriving_ = true;
        if (unread == 0) continue;
        unread_by_fd.emplace_back(unread, fd);
        total += unread;
    }
    // The largest first: over the per-connection bound, then while all together are over.
    std::sort(unread_by_fd.rbegin(), unread_by_fd.rend());
    for (const auto& [unread, fd] : unread_by_fd) {
        const bool over_one = unread > limits_.max_unread_bytes;
        const bool over_all = total > limits_.max_unread_bytes_total;
        if (!over_one && !over_all) break;
        total -= unread;
        net::drop_connection(fd);
        delivered_bytes_.erase(fd);  // not looked at again until the descriptor is reused
        const std::optional<std::string> peer = ledger_.key_of(fd);
        const std::string reason =
            std::to_string(unread) + " bytes received that are no whole message, over " +
            (over_one
                 ? "max_unread_bytes = " + std::to_string(limits_.max_unread_bytes)
                 : "max_unread_bytes_total = " + std::to_string(limits_.max_unread_bytes_total) +
                       " with the other connections") +
            "; the connection is closed before the rest arrives";
        spdlog::warn("{}: {}", peer ? "'" + *peer + "'" : std::string("a connection"), reason);
        // Recorded for a registered peer known on this connection; a connection that never
        // sent a whole message costs no record (it may be anyone who passed the handshake).
        if (peer) (void)audit_.record(*peer, "connection", unread, "", "refused", reason);
    }
}

void ConnectionPolicy::sweep() {
    auto now = clock_.now();
    for (auto it = pending_drops_.begin(); it != pending_drops_.end();) {
        if (it->second > now) {
            ++it;
            continue;
        }
        net::drop_connection(it->first);
        it = pending_drops_.erase(it);
    }
    if (now - last_revocation_sweep_ < std::chrono::milliseconds(500)) return;
    last_revocation_sweep_ = now;
    // Every connection accepted before `instant` that is still silent goes; then no admission
    // older than `instant` can belong to an open connection that is not known by its
    // descriptor (ConnectionLedger).
    const auto instant = now - limits_.first_message_timeout;
    for (auto it = silent_since_.begin(); it != silent_since_.end();) {
        if (it->second >= instant) {
            ++it;
            continue;
        }
        spdlog::info(
            "a connection delivered no message within first_message_timeout = {} ms "
            "of being accepted; closed",
            limits_.first_message_timeout.count());
        net::drop_connection(it->first);
        it = silent_since_.erase(it);
    }
    ledger_.expire_admissions(instant);
    Result<SiteList> list = sites_.get();
    if (!list.ok()) return;
    for (const auto& [peer, fds] : ledger_.known_connections()) {
        const SiteEntry* entry = list->find_name(peer);
        if (entry != nullptr && !entry->revoked) continue;
        // A message it sent before the revocation is still answered (refused) first.
        for (int fd : fds) schedule_drop(fd, std::chrono::milliseconds(1000));
    }
}

}  // namespace sb::coord
