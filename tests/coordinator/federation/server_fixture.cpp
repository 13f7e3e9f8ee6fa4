#include "tests/coordinator/federation/server_fixture.h"

#include <catch2/catch.hpp>
#include <chrono>
#include <stdexcept>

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

}  // namespace sb::test
