#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <zmq.hpp>

#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/util/clock.h"
#include "common/util/json.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/broker.h"
#include "coordinator/server/connection_policy.h"
#include "coordinator/server/job_queue.h"
#include "coordinator/server/registry_index.h"
#include "coordinator/server/request_tally.h"
#include "coordinator/server/server.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/uploads.h"

// What the loop thread does with each message a peer sends: bounds and decodes it, authorises
// it (a registered, non-revoked peer on a connection within its key's limit; the role the
// request kind needs), then answers it (ping, list-models, audit-head, publish-begin and
// -chunk: fast, bounded work) or hands it on (publish-commit to the registry thread, a transfer
// to the broker or the coordinator's own threads). A worker's messages go to the broker.
// A key over its rate (ConnectionPolicy::admit_message) is refused "rate limited" before the
// message is looked at further. Every message that may change something or carries evidence
// (publish, transfer, audit-head, a refusal of a registered peer's request, a message over the
// size limits) gets one audit record, accepted or refused with the reason; requests that change
// nothing (ping, list-models, malformed, rate limited) are counted (RequestTally) and written as
// one "requests" record per key per request_summary_interval by summarize().
//
// A new request kind gets one `on` overload here (and its role in role_required). Loop thread
// only.
namespace sb::coord {

class RequestHandlers {
public:
    // What the handlers use of the server; each must outlive them.
    struct Parts {
        const ServerOptions& options;
        ReloadingFile<SiteList>& sites;
        RegistryIndex& index;
        UploadArea& uploads;
        ConnectionPolicy& connections;
        JobQueues& jobs;
        Broker& broker;
        AuditRecorder& audit;
        const net::SecretIdentity& identity;
    };
    explicit RequestHandlers(Parts parts) : p_(parts) {}

    // Handles one message that arrived on `router`.
    void handle(zmq::socket_t& router, const net::InboundMessage& message);
    // Writes one "requests" record per key with counted requests when request_summary_interval
    // has passed since the last summary (or `final_summary`, at shutdown). A key whose record
    // cannot be written keeps its counts for the next summary.
    void summarize(bool final_summary);

private:
    // One message being handled: where it came from, its request id and kind, its peer.
    struct Call {
        zmq::socket_t& router;
        const net::InboundMessage& message;
        uint64_t id = 0;   // the request id as peeked before decoding
        std::string peer;  // the ZAP User-Id of its connection
        std::string kind;  // request_kind, or "malformed"
    };
    // Records `why` as a refusal of `call` (with `detail`) and answers it with the error.
    void refuse(const Call& call, const Status& why, json::Object detail = {});
    // Records `call` as accepted (with `detail`); false (and the request is refused as "audit
    // log unavailable") when the record cannot be written.
    bool accept(const Call& call, const std::string& reason = "", json::Object detail = {});
    void send(const Call& call, const std::vector<std::string>& frames);

    void on(const Call& call, const net::Request& request, const net::PingRequest& ping);
    void on(const Call& call, const net::Request& request, const net::AuditHeadRequest& head);
    void on(const Call& call, const net::Request& request, const net::ListModelsRequest& list);
    void on(const Call& call, const net::Request& request, const net::PublishBeginRequest& begin);
    void on(const Call& call, const net::Request& request, const net::PublishChunkRequest& chunk);
    void on(const Call& call, const net::Request& request, const net::PublishCommitRequest& commit);
    void on(const Call& call, const net::Request& request, const net::TransferRequest& transfer);
    // Why no transfer worker may run `client`'s transfer between `from` and `to` (through
    // `bases`): the operator's rule that forbids it, for the audit record; empty when none does.
    std::string workers_forbidden(const std::string& client, const RegistryEntry& from,
                                  const RegistryEntry& to,
                                  const std::vector<RegistryEntry>& bases) const;

    Parts p_;
    RequestTally tally_;  // requests that change nothing, since each key's last summary
    util::Clock::time_point last_summary_ = p_.options.clock->now();  // options.clock
};

}  // namespace sb::coord
