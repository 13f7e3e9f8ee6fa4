#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "common/audit/audit_log.h"
#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "coordinator/server/server.h"
#include "coordinator/store/sites.h"
#include "tests/test_support.h"

// An in-process coordinator on 127.0.0.1 (a real store, real keys, real sockets) for tests of the
// server; tests that need a separate process (kill -9) run `coordinator serve` instead.
namespace sb::test {

struct Peer {
    std::string name;
    net::SecretIdentity identity;
};

class ServerFixture {
public:
    ServerFixture();
    ~ServerFixture();

    // Registers a new peer key under `name` with `role` and returns it.
    Peer add_peer(const std::string& name, coord::Role role);
    // A peer whose key is not on the allowlist.
    Peer stranger();

    // Starts the server in a thread (bind tcp://127.0.0.1:*), waits until it listens.
    void start(coord::BundleValidator validator = {}, coord::TransferHandler transfer = {},
               int workers = 2, int transfer_queue = 8);
    // Asks it to stop and joins; returns what run() returned.
    Status stop();

    net::Client client(const Peer& peer, std::chrono::milliseconds connect_timeout =
                                             std::chrono::milliseconds(5000)) const;

    // Applied to the server's options by start() (limits, intervals a test wants smaller).
    std::function<void(coord::ServerOptions&)> start_options;

    const std::filesystem::path& store() const { return store_; }
    const std::string& endpoint() const { return endpoint_; }
    const net::PublicIdentity& coordinator_key() const { return coordinator_key_; }

private:
    TempDir dir_;
    std::filesystem::path store_;
    net::PublicIdentity coordinator_key_;
    std::unique_ptr<coord::Server> server_;
    std::thread thread_;
    std::atomic<bool> stop_{false};
    std::atomic<bool> listening_{false};
    std::string endpoint_;
    Status result_;
};

// A raw CURVE DEALER of `peer`, connected to `server`: for bytes the protocol encoder would never
// produce, and for requests sent without waiting for each reply.
// A raw CURVE DEALER of a registered peer, for messages the protocol encoder would not produce
// and for watching its connection (a monitor of its handshakes and disconnects).
struct RawPeer {
    zmq::context_t context{1};
    zmq::socket_t socket{context, zmq::socket_type::dealer};
    zmq::socket_t monitor{context, zmq::socket_type::pair};
    // Connects to the server, or to `via` (a relay in front of it) when given; without
    // `reconnect`, a connection the server closes is not replaced.
    RawPeer(const Peer& peer, const ServerFixture& server, std::string via = "",
            bool reconnect = true);
    void send(const std::vector<std::string>& frames);
    // Waits for the monitor event `wanted` (ZMQ_EVENT_*), up to `timeout`; `value` gets its
    // value (the ZAP status of a HANDSHAKE_FAILED_AUTH).
    bool wait_event(uint16_t wanted, std::chrono::milliseconds timeout, uint32_t* value = nullptr);
    // The next reply (its frames kept in `storage`), or nothing within `timeout`.
    std::optional<net::Reply> receive(std::vector<std::string>& storage,
                                      std::chrono::milliseconds timeout = std::chrono::seconds(10));
};

// The records of a store's audit log, which must verify.
std::vector<audit::Record> audit_records(const std::filesystem::path& store);

}  // namespace sb::test
