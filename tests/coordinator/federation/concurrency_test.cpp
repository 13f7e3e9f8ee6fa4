// The server's threads: a slow transfer on a worker never holds up a publish or a listing, and
// a bounded queue turns excess transfers away as busy.
#include <atomic>
#include <catch2/catch.hpp>
#include <future>
#include <mutex>

#include "common/bundle/bundle_check.h"
#include "common/net/uploader.h"
#include "common/util/clock.h"
#include "common/util/fs.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/walk_models.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

// A one-shot latch: wait() returns once open() was called (by any thread, any number of times).
class Gate {
public:
    void open() {
        std::call_once(once_, [this] { promise_.set_value(); });
    }
    void wait() const { opened_.wait(); }
    bool wait_for(std::chrono::seconds limit) const {
        return opened_.wait_for(limit) == std::future_status::ready;
    }

private:
    std::promise<void> promise_;
    std::shared_future<void> opened_ = promise_.get_future().share();
    std::once_flag once_;
};

// Opens a gate when it goes out of scope.
struct OpenOnExit {
    Gate& gate;
    ~OpenOnExit() { gate.open(); }
};

Result<net::UploadResult> publish_model(test::ServerFixture& server, const test::Peer& peer,
                                        const std::filesystem::path& model_dir) {
    auto manifest = util::read_file(model_dir / "manifest.json", 1 << 20);
    auto weights = util::read_file(model_dir / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    auto b = bundle::sign_bundle(*manifest, *weights, peer.identity.signing_secret,
                                 peer.identity.public_identity.signing_key, peer.name,
                                 util::unix_ms(util::Clock::real().wall_now()));
    REQUIRE(b.ok());
    auto client = server.client(peer);
    return net::upload_bundle(client, b->style, b->manifest, b->signature, b->weights,
                              server.coordinator_key().signing_key);
}

}  // namespace

TEST_CASE(
    "server: a slow transfer does not block publishing or listing and excess transfers are busy",
    "[coordinator][federation][integration]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto a = server.add_peer("clinic-a", coord::Role::kSite);
    auto b = server.add_peer("clinic-b", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    coord::Registry registry(coord::StorePaths{server.store()}.models());
    coord::TransferService transfers(registry, 4);
    // The transfer is "slow" because its handler holds the only worker until the test lets it
    // go: what runs beside it is decided by the test, not by how fast the machine is.
    Gate started;
    Gate release;
    server.start(
        coord::make_bundle_validator(),
        [&](const net::TransferRequest& request, std::string_view bvh,
            const coord::RegistryEntry& from, const coord::RegistryEntry& to,
            const coord::TransferControl& control) {
            started.open();
            release.wait();
            return transfers.run(request, bvh, from, to, control);
        },
        /*workers=*/1, /*transfer_queue=*/0);
    test::write_walk_model(dir / "stomp", "stomp", 1);
    test::write_walk_model(dir / "glide", "glide", 2);
    REQUIRE(publish_model(server, a, dir / "stomp").ok());
    REQUIRE(publish_model(server, b, dir / "glide").ok());

    std::string motion = test::walk_bvh(90);
    net::TransferRequest slow;
    slow.from_style = "stomp";
    slow.to_style = "glide";
    slow.method = "kmcg";
    slow.steps = 10;
    std::atomic<bool> transfer_done{false};
    auto pending = std::async(std::launch::async, [&] {
        auto client = server.client(viewer);
        auto reply = client.call(slow, motion, 300s, false);
        transfer_done = true;
        return reply;
    });
    // Declared after `pending`, so it is destroyed first: a failed REQUIRE below still lets the
    // transfer finish and the reply arrive instead of hanging the test.
    OpenOnExit release_on_exit{release};
    // The worker holds the transfer; publish and list while it does.
    REQUIRE(started.wait_for(60s));
    test::write_walk_model(dir / "stomp2", "stomp", 3);
    auto published = publish_model(server, a, dir / "stomp2");
    auto listed = server.client(b).call(net::ListModelsRequest{}, {}, 30s, true);
    REQUIRE(published.ok());
    CHECK(published->receipt.version == 2);
    REQUIRE(listed.ok());
    CHECK(std::get<net::ModelsReply>(listed->body).models.size() == 3);

    // The only worker is busy and no transfer may wait: the next one is turned away at once.
    auto second = server.client(viewer).call(slow, motion, 30s, false);
    REQUIRE_FALSE(second.ok());
    CHECK(second.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(second.status().message(), Catch::Contains("busy"));
    CHECK_FALSE(transfer_done.load());  // all of the above happened while it was held

    release.open();
    auto result = pending.get();
    REQUIRE(result.ok());
    CHECK(std::holds_alternative<net::TransferReply>(result->body));
    REQUIRE(server.stop().ok());
}
