#include "tests/coordinator/federation/server_fixture.h"

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstring>
#include <iterator>
#include <stdexcept>
#include <string_view>
#include <zmq_addon.hpp>

#include "coordinator/store/store.h"

namespace sb::test {

ServerFixture::ServerFixture() : dir_("sbfed"), store_(dir_ / "store") {
    auto identity = coord::init_store(store_);
    if (!identity.ok()) throw std::runtime_error(identity.status().message());
    coordinator_key_ = *identity;
}

ServerFixture::~ServerFixture() {
    if (thread_.joinable()) (void)stop();
}

Peer ServerFixture::add_peer(const std::string& name, coord::Role role) {
    auto identity = net::generate_identity();
    REQUIRE(identity.ok());
    auto added =
        coord::add_site(coord::StorePaths{store_}.sites(), name, role, identity->public_identity);
    REQUIRE(added.ok());
    return Peer{name, *identity};
}

Peer ServerFixture::stranger() {
    auto identity = net::generate_identity();
    REQUIRE(identity.ok());
    return Peer{"stranger", *identity};
}

void ServerFixture::start(coord::BundleValidator validator, coord::TransferHandler transfer,
                          int workers, int transfer_queue) {
    coord::ServerOptions options;
    options.store = store_;
    options.bind = "tcp://127.0.0.1:*";
    options.config.workers = workers;
    options.config.transfer_queue = transfer_queue;
    options.poll_interval = std::chrono::milliseconds(20);
    if (start_options) start_options(options);
    auto server = coord::Server::open(options, std::move(validator), std::move(transfer));
    REQUIRE(server.ok());
    server_ = std::move(*server);
    stop_ = false;
    listening_ = false;
    thread_ = std::thread([this] {
        result_ = server_->run([this] { return stop_.load(); },
                               [this](const std::string& endpoint) {
                                   endpoint_ = endpoint;
                                   listening_ = true;
                               });
        listening_ = true;  // also when run() failed early, so start() does not wait forever
    });
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!listening_ && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    REQUIRE(listening_);
    REQUIRE(!endpoint_.empty());
}

Status ServerFixture::stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    server_.reset();
    return result_;
}

net::Client ServerFixture::client(const Peer& peer,
                                  std::chrono::milliseconds connect_timeout) const {
    net::ClientOptions options;
    options.endpoint = endpoint_;
    options.identity = peer.identity;
    options.coordinator_curve_public = coordinator_key_.curve_public;
    options.connect_timeout = connect_timeout;
    return net::Client(options);
}

RawPeer::RawPeer(const Peer& peer, const ServerFixture& server, std::string via, bool reconnect) {
    static std::atomic<int> counter{0};
    const std::string endpoint = "inproc://raw-peer-monitor-" + std::to_string(counter++);
    socket.set(zmq::sockopt::linger, 0);
    socket.set(zmq::sockopt::curve_serverkey, server.coordinator_key().curve_public);
    socket.set(zmq::sockopt::curve_publickey, peer.identity.public_identity.curve_public);
    socket.set(zmq::sockopt::curve_secretkey, peer.identity.curve_secret);
    if (!reconnect) socket.set(zmq::sockopt::reconnect_ivl, -1);
    REQUIRE(zmq_socket_monitor(socket.handle(), endpoint.c_str(),
                               ZMQ_EVENT_HANDSHAKE_SUCCEEDED | ZMQ_EVENT_HANDSHAKE_FAILED_AUTH |
                                   ZMQ_EVENT_DISCONNECTED) == 0);
    monitor.set(zmq::sockopt::linger, 0);
    monitor.connect(endpoint);
    socket.connect(via.empty() ? server.endpoint() : via);
}

bool RawPeer::wait_event(uint16_t wanted, std::chrono::milliseconds timeout, uint32_t* value) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
        zmq::pollitem_t item{monitor.handle(), 0, ZMQ_POLLIN, 0};
        zmq::poll(&item, 1, std::chrono::milliseconds(50));
        if ((item.revents & ZMQ_POLLIN) == 0) continue;
        zmq::message_t event;
        (void)monitor.recv(event);
        if (event.more()) {
            zmq::message_t address;
            (void)monitor.recv(address);
        }
        uint16_t id = 0;
        std::memcpy(&id, event.data(), 2);
        if (value != nullptr) std::memcpy(value, static_cast<const char*>(event.data()) + 2, 4);
        if (id == wanted) return true;
    }
    return false;
}

void RawPeer::send(const std::vector<std::string>& frames) {
    std::vector<zmq::const_buffer> parts;
    for (const std::string& frame : frames) parts.push_back(zmq::buffer(frame));
    (void)zmq::send_multipart(socket, parts);
}

std::optional<net::Reply> RawPeer::receive(std::vector<std::string>& storage,
                                           std::chrono::milliseconds timeout) {
    zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
    zmq::poll(&item, 1, timeout);
    if ((item.revents & ZMQ_POLLIN) == 0) return std::nullopt;
    std::vector<zmq::message_t> parts;
    (void)zmq::recv_multipart(socket, std::back_inserter(parts));
    storage.clear();
    for (const zmq::message_t& part : parts) storage.push_back(part.to_string());
    std::vector<std::string_view> views(storage.begin(), storage.end());
    auto reply = net::decode_reply(views);
    REQUIRE(reply.ok());
    return *reply;
}

std::vector<audit::Record> audit_records(const std::filesystem::path& store) {
    auto report = audit::verify_log(coord::StorePaths{store}.audit_log(), true);
    REQUIRE(report.ok());
    REQUIRE(report->ok);
    return report->parsed;
}

}  // namespace sb::test
