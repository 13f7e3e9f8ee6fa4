// The coordinator under attack, over real CURVE sockets on 127.0.0.1 with a real store, real
// bundles and the real transfer service: the audit log fails closed, and what the log keeps of a
// client's failed transfer is a fixed code, never the client's bytes.
#include <arpa/inet.h>
#include <fcntl.h>
#include <linux/fs.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <torch/torch.h>
#include <unistd.h>
#include <zmq.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/net/uploader.h"
#include "common/util/clock.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"
#include "tests/common/bundle/bundle_fixtures.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/signed_bundles.h"
#include "tests/coordinator/federation/walk_models.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

size_t model_count(const test::ServerFixture& server) {
    auto entries = coord::Registry(coord::StorePaths{server.store()}.models()).scan();
    REQUIRE(entries.ok());
    return entries->size();
}

std::vector<audit::Record> records(const test::ServerFixture& server) {
    auto report = audit::verify_log(coord::StorePaths{server.store()}.audit_log(), true);
    REQUIRE(report.ok());
    REQUIRE(report->ok);
    return report->parsed;
}

// Makes a file immutable (chattr +i) while it lives: writes through descriptors already open
// fail with EPERM, as on a disk that refuses writes. Needs CAP_LINUX_IMMUTABLE (root here).
class ImmutableFile {
public:
    explicit ImmutableFile(const std::filesystem::path& path) : path_(path) { ok_ = set(true); }
    ~ImmutableFile() { (void)set(false); }
    bool ok() const { return ok_; }

private:
    bool set(bool on) {
        int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) return false;
        int flags = 0;
        bool done = ::ioctl(fd, FS_IOC_GETFLAGS, &flags) == 0;
        if (done) {
            flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
            done = ::ioctl(fd, FS_IOC_SETFLAGS, &flags) == 0;
        }
        ::close(fd);
        return done;
    }
    std::filesystem::path path_;
    bool ok_ = false;
};

std::string walk_bvh() {
    auto text = util::read_file(test::data_dir() / "bvh" / "valid" / "six_channels_zyx_metres.bvh",
                                1 << 24);
    REQUIRE(text.ok());
    return *text;
}

void require_audit_unavailable(const Result<net::ClientReply>& reply, const std::string& what) {
    INFO(what);
    REQUIRE_FALSE(reply.ok());
    CHECK(reply.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(reply.status().message(), Catch::Contains("audit log unavailable"));
}

// Starts `server` with the bundle validator and `transfers` running its transfers, each counted
// in `runs`.
void start_with_transfers(test::ServerFixture& server, coord::TransferService& transfers,
                          std::atomic<int>& runs) {
    server.start(
        coord::make_bundle_validator(),
        [&transfers, &runs](const net::TransferRequest& request, std::string_view bvh,
                            const coord::RegistryEntry& from, const coord::RegistryEntry& to,
                            const coord::TransferControl& control) {
            ++runs;
            return transfers.run(request, bvh, from, to, control);
        });
}

}  // namespace

TEST_CASE(
    "security: with the audit log unwritable, publish and transfer are refused while pings and "
    "listings are answered and counted",
    "[coordinator][security][audit][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    coord::Registry registry(coord::StorePaths{server.store()}.models());
    coord::TransferService transfers(registry, 2);
    std::atomic<int> transfers_run{0};
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.request_summary_interval = std::chrono::hours(24);  // at shutdown only
    };
    start_with_transfers(server, transfers, transfers_run);
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());

    // A second bundle, staged completely but not committed yet.
    test::SignedBundle second = test::make_signed_bundle(dir, site, "stomp", 2);
    const std::string upload = test::stage_upload(server, site, second);
    auto uploader = server.client(site);
    // The same bundle's publish-begin, sent again below while the log is unwritable.
    const net::PublishBeginRequest begin{
        "stomp", second.manifest.size(), second.signature.size(), second.weights.size(),
        util::sha256_hex(second.manifest + second.signature + second.weights)};
    const auto audit_path = coord::StorePaths{server.store()}.audit_log();
    const size_t records_before = records(server).size();

    {
        ImmutableFile frozen(audit_path);
        REQUIRE(frozen.ok());
        auto viewer_client = server.client(viewer);
        // Pings and listings change nothing: they are answered and counted; their summary
        // is written once the log takes writes again (below).
        REQUIRE(server.client(site).call(net::PingRequest{}, {}, 5s, true).ok());
        REQUIRE(viewer_client.call(net::ListModelsRequest{}, {}, 5s, true).ok());
        require_audit_unavailable(uploader.call(net::PublishCommitRequest{upload}, {}, 60s, false),
                                  "publish-commit");
        net::TransferRequest transfer;
        transfer.from_style = "stomp";
        transfer.to_style = "stomp";
        transfer.steps = 2;
        require_audit_unavailable(viewer_client.call(transfer, walk_bvh(), 30s, false), "transfer");
        require_audit_unavailable(uploader.call(begin, {}, 10s, true), "publish-begin");
    }
    // Nothing became visible: the registry holds the first version only, the refused commit's
    // staging is gone, no transfer ran, and the log holds no record of any of it.
    CHECK(model_count(server) == 1);
    CHECK(std::filesystem::is_empty(coord::StorePaths{server.store()}.uploads()));
    CHECK(transfers_run == 0);
    CHECK(records(server).size() == records_before);

    // Once the log takes writes again, so does the coordinator, and the chain is intact.
    auto pong = server.client(site).ping();
    REQUIRE(pong.ok());
    auto listed = server.client(viewer).call(net::ListModelsRequest{}, {}, 5s, true);
    REQUIRE(listed.ok());
    CHECK(std::get<net::ModelsReply>(listed->body).models.size() == 1);
    REQUIRE(server.stop().ok());
    // One summary per key at shutdown, counting what was answered while the log was unwritable.
    const std::vector<audit::Record> after = records(server);
    REQUIRE(after.size() == records_before + 2);
    CHECK(after[records_before].entry.peer == "clinic-a");
    CHECK(after[records_before].entry.kind == "requests");
    CHECK(after[records_before].entry.detail.at("accepted").as_object().at("ping").as_int() == 2);
    CHECK(after[records_before + 1].entry.peer == "viewer");
    CHECK(after[records_before + 1]
              .entry.detail.at("accepted")
              .as_object()
              .at("list-models")
              .as_int() == 2);
}

TEST_CASE("security: a failed transfer is recorded with a fixed code, not the client's bytes",
          "[coordinator][security][audit][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    coord::Registry registry(coord::StorePaths{server.store()}.models());
    coord::TransferService transfers(registry, 2);
    std::atomic<int> transfers_run{0};
    start_with_transfers(server, transfers, transfers_run);
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());

    // A motion on the model's rig (test::legged_skeleton), so that it passes the header checks
    // and fails in its frame lines, with a parse error that quotes a joint name and a frame
    // value, both holding bytes that are not UTF-8: the root's name carries an exporter's
    // namespace (dropped when compared with the model's "Hips"), its frame line a word where a
    // number belongs.
    const std::string rotations = "CHANNELS 3 Zrotation Xrotation Yrotation\n";
    auto leg = [&](const std::string& side, const std::string& x) {
        return "JOINT " + side + "UpLeg\n{\nOFFSET " + x + " -0.05 0\n" + rotations + "JOINT " +
               side + "Foot\n{\nOFFSET 0 -0.8 0\n" + rotations + "JOINT " + side +
               "Toe\n{\nOFFSET 0 -0.05 0.12\n" + rotations +
               "End Site\n{\nOFFSET 0 0 0.05\n}\n}\n}\n}\n";
    };
    std::string motion =
        "HIERARCHY\nROOT Patient_Jane_Doe\xff:Hips\n{\nOFFSET 0 0.9 0\n"
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n" +
        leg("Left", "0.1") + leg("Right", "-0.1") +
        "}\nMOTION\nFrames: 1\nFrame Time: 0.0333333\n0 0.9 0 0 Diagnosis_\xfe\x80";
    for (int i = 0; i < 19; ++i) motion += " 0";  // the root's Yrotation, six joints' three
    motion += "\n";
    net::TransferRequest transfer;
    transfer.from_style = "stomp";
    transfer.to_style = "stomp";
    transfer.steps = 2;
    auto reply = server.client(viewer).call(transfer, motion, 30s, false);
    REQUIRE_FALSE(reply.ok());
    CHECK(reply.status().code() == StatusCode::kInvalidArgument);
    // The client hears the parser's message (its frame line, not the skeleton check), which
    // quotes its motion; the log must not keep it.
    CHECK_THAT(reply.status().message(), Catch::Contains("is not a number"));
    CHECK_THAT(reply.status().message(),
               Catch::Contains("Diagnosis") || Catch::Contains("Patient"));
    // A hierarchy the header check already refuses (on the server's loop, before any worker):
    // the same for the log.
    const std::string bad_header =
        "HIERARCHY\nROOT Patient_John_Roe\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 3 Xposition Yposition Diagnosis_\xfe\x80\n}\nMOTION\nFrames: 1\n"
        "Frame Time: 0.0333333\n1 2 3\n";
    auto refused = server.client(viewer).call(transfer, bad_header, 30s, false);
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(refused.status().message(), Catch::Contains("Patient_John_Roe"));
    REQUIRE(server.stop().ok());

    auto text = util::read_file(coord::StorePaths{server.store()}.audit_log(), 1 << 24);
    REQUIRE(text.ok());
    CHECK(text->find("Patient") == std::string::npos);
    CHECK(text->find("Diagnosis") == std::string::npos);
    int failed = 0;
    int refused_requests = 0;
    for (const audit::Record& r : records(server)) {
        if (r.entry.kind == "transfer" && r.entry.decision == "refused") {
            ++refused_requests;
            CHECK(r.entry.reason == "the motion sent is not a valid BVH file");
            CHECK(r.entry.detail.at("error").as_string() == "invalid_argument");
        }
        if (r.entry.kind != "transfer-reply") continue;
        ++failed;
        CHECK(r.entry.decision == "failed");
        CHECK(r.entry.reason == "transfer failed: invalid_argument");
        CHECK(r.entry.detail.at("error").as_string() == "invalid_argument");
    }
    CHECK(failed == 1);
    CHECK(refused_requests == 1);
}

TEST_CASE("security: the memory bomb and a motion on another rig are refused from the header",
          "[coordinator][security][bounds]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    coord::Registry registry(coord::StorePaths{server.store()}.models());
    coord::TransferService transfers(registry, 2);
    std::atomic<int> transfers_run{0};
    start_with_transfers(server, transfers, transfers_run);
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());
    net::TransferRequest transfer;
    transfer.from_style = "stomp";
    transfer.to_style = "stomp";
    transfer.steps = 2;
    auto client = server.client(viewer);

    // The bomb of issue 26 (4096 joints, 600000 frame lines: 80 GB if parsed), sent raw: refused
    // on the loop at its 513th joint, before any worker or model.
    auto bomb = client.call(transfer, test::bvh_memory_bomb(), 30s, false);
    REQUIRE_FALSE(bomb.ok());
    CHECK(bomb.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(bomb.status().message(),
               Catch::Contains("more than 512 joints, the reader's limit max_joints"));
    CHECK(transfers_run == 0);
    REQUIRE(server.client(site).ping().ok());

    // A motion on another rig (CMU's 31 joints): refused from its header against the source
    // model's manifest, before its frames are parsed or any weights load. The weights are gone,
    // so reaching them would fail otherwise.
    std::filesystem::remove(registry.version_dir("stomp", 1) / "weights.safetensors");
    auto cmu = util::read_file(test::data_dir() / "bvh" / "real_like" / "cmu_cgspeed.bvh", 1 << 24);
    REQUIRE(cmu.ok());
    auto rig = client.call(transfer, *cmu, 30s, false);
    REQUIRE_FALSE(rig.ok());
    CHECK(rig.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(rig.status().message(),
               Catch::Contains("the motion sent: the motion has 31 joints, model 'stomp' v1"));
    CHECK(transfers_run == 1);
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: a flood of unregistered keys costs one audit record while peers keep working",
          "[coordinator][security][zap]") {
    test::ServerFixture server;
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    server.start_options = [](coord::ServerOptions& options) {
        // Only the shutdown summary, however long the flood takes on a loaded machine (it took
        // 87 s beside four builds on two cores, past the default 60 s interval).
        options.limits.refusal_summary_interval = std::chrono::hours(24);
        // The registered client pings back to back for as long as the flood lasts, far past
        // its own token bucket (request_bounds_test tests that): here it must never be limited.
        options.limits.rate_limit_per_second = 1e6;
        options.limits.rate_limit_burst = 1000000;
    };
    server.start();
    constexpr int kStrangers = 5000;
    std::atomic<int> refused{0};
    std::atomic<int> next{0};
    std::vector<std::thread> flood;
    for (int t = 0; t < 3; ++t) {
        flood.emplace_back([&] {
            while (next++ < kStrangers) {
                auto stranger = server.stranger();  // a fresh key every time
                auto pong = server.client(stranger).ping();
                if (!pong.ok() && pong.status().code() == StatusCode::kPermissionDenied) ++refused;
            }
        });
    }
    // The registered client keeps being answered while the flood runs. (30 s is a guard against
    // a server that stopped answering, not a speed: beside other tests on 2 cores a reply may
    // take seconds.)
    auto client = server.client(viewer);
    int pings = 0;
    int answered = 0;
    while (next.load() < kStrangers) {
        ++pings;
        if (client.call(net::PingRequest{}, {}, 30s, true).ok()) ++answered;
    }
    for (std::thread& t : flood) t.join();
    CHECK(refused == kStrangers);
    CHECK(answered == pings);
    CHECK(pings >= 1);
    REQUIRE(server.stop().ok());

    int connect_records = 0;
    int other_records = 0;  // anything but the registered client's own pings
    for (const audit::Record& r : records(server)) {
        if (r.entry.peer != "viewer") ++other_records;
        if (r.entry.kind != "connect") continue;
        ++connect_records;
        CHECK(r.entry.peer == "unauthenticated");
        CHECK(r.entry.detail.at("refused").as_int() >= kStrangers);
        CHECK(r.entry.detail.at("addresses").as_object().at("127.0.0.1").as_int() >= kStrangers);
        CHECK(r.entry.detail.at("keys").as_array().size() <= 8);
    }
    CHECK(connect_records == 1);  // the shutdown summary; the interval never passed
    CHECK(other_records <= 10);   // 5000 strangers may cost at most 10 records
}

TEST_CASE("security: refused handshakes are summarized once per interval",
          "[coordinator][security][zap]") {
    util::ManualClock clock;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [&clock](coord::ServerOptions& options) {
        options.limits.refusal_summary_interval = std::chrono::milliseconds(200);
        options.clock = &clock;
    };
    server.start();
    auto stranger = server.stranger();
    REQUIRE_FALSE(server.client(stranger).ping().ok());
    std::vector<audit::Record> connects;
    auto read_connects = [&] {
        connects.clear();
        for (const audit::Record& r : records(server)) {
            if (r.entry.kind == "connect") connects.push_back(r);
        }
        return connects.size();
    };
    // The refusal is counted; a ping answered after it means the loop has looked at the
    // interval since, and before it has passed there is no summary.
    REQUIRE(server.client(site).ping().ok());
    CHECK(read_connects() == 0);
    // Once it has passed the loop writes one, at its next turn (waited for, not slept on).
    clock.advance(std::chrono::milliseconds(200));
    const auto guard = std::chrono::steady_clock::now() + 30s;
    while (read_connects() == 0 && std::chrono::steady_clock::now() < guard) {
        std::this_thread::sleep_for(50ms);
    }
    REQUIRE(connects.size() == 1);
    const json::Object& detail = connects[0].entry.detail;
    CHECK(detail.at("interval_s").as_double() == 0.2);  // the clock's step, not the machine's
    CHECK(detail.at("reasons").as_object().count("key is not registered") == 1);
    REQUIRE_FALSE(server.client(server.stranger()).ping().ok());
    REQUIRE(server.stop().ok());
    CHECK(read_connects() == 2);  // the second refusal: in the shutdown summary
}

namespace {

using test::RawPeer;

// A TCP relay on 127.0.0.1 in front of the server that passes at most `budget` bytes from its
// one peer on (replies pass unbounded): what the peer sends beyond never reaches the server. It
// ends when either side closes; server_closed() says whether the server did.
class CappedRelay {
public:
    CappedRelay(const std::string& server_endpoint, uint64_t budget) : budget_(budget) {
        listener_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        REQUIRE(listener_ >= 0);
        sockaddr_in address{};
        address.sin_family = AF_INET;
        address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        REQUIRE(::bind(listener_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0);
        REQUIRE(::listen(listener_, 1) == 0);
        socklen_t length = sizeof(address);
        REQUIRE(::getsockname(listener_, reinterpret_cast<sockaddr*>(&address), &length) == 0);
        endpoint_ = "tcp://127.0.0.1:" + std::to_string(ntohs(address.sin_port));
        server_port_ = static_cast<uint16_t>(
            std::stoi(server_endpoint.substr(server_endpoint.rfind(':') + 1)));
        thread_ = std::thread([this] { run(); });
    }
    ~CappedRelay() {
        stop_ = true;
        thread_.join();
        ::close(listener_);
    }
    const std::string& endpoint() const { return endpoint_; }
    // Waits (up to `guard`) until the relay has ended.
    bool wait_done(std::chrono::milliseconds guard) {
        std::unique_lock lock(mutex_);
        return done_cv_.wait_for(lock, guard, [&] { return done_; });
    }
    bool server_closed() const { return server_closed_; }
    uint64_t forwarded() const { return forwarded_; }

private:
    void run() {
        int peer = -1;
        while (!stop_ && peer < 0) {
            pollfd item{listener_, POLLIN, 0};
            if (::poll(&item, 1, 50) > 0)
                peer = ::accept4(listener_, nullptr, nullptr, SOCK_CLOEXEC);
        }
        int server = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        sockaddr_in address{};
        address.sin_family = AF_INET;
        address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        address.sin_port = htons(server_port_);
        bool open = peer >= 0 && server >= 0 &&
                    ::connect(server, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0;
        std::vector<char> buffer(1 << 16);
        while (open && !stop_) {
            // Past the budget the peer is not read any more: its bytes wait in its own buffers.
            pollfd items[2] = {{server, POLLIN, 0},
                               {peer, static_cast<short>(forwarded_ < budget_ ? POLLIN : 0), 0}};
            if (::poll(items, 2, 50) <= 0) continue;
            if (items[0].revents != 0) {
                ssize_t n = ::recv(server, buffer.data(), buffer.size(), 0);
                if (n <= 0) {
                    server_closed_ = true;
                    break;
                }
                open = send_all(peer, buffer.data(), static_cast<size_t>(n));
            }
            if (open && items[1].revents != 0) {
                const size_t room =
                    static_cast<size_t>(std::min<uint64_t>(buffer.size(), budget_ - forwarded_));
                ssize_t n = ::recv(peer, buffer.data(), room, 0);
                if (n <= 0) break;
                forwarded_ += static_cast<uint64_t>(n);
                if (!send_all(server, buffer.data(), static_cast<size_t>(n))) {
                    server_closed_ = true;
                    break;
                }
            }
        }
        if (server >= 0) ::close(server);
        if (peer >= 0) ::close(peer);
        std::lock_guard lock(mutex_);
        done_ = true;
        done_cv_.notify_all();
    }
    static bool send_all(int fd, const char* data, size_t size) {
        while (size > 0) {
            ssize_t n = ::send(fd, data, size, MSG_NOSIGNAL);
            if (n <= 0) return false;
            data += n;
            size -= static_cast<size_t>(n);
        }
        return true;
    }

    const uint64_t budget_;
    int listener_ = -1;
    uint16_t server_port_ = 0;
    std::string endpoint_;
    std::thread thread_;
    std::atomic<bool> stop_{false};
    std::atomic<bool> server_closed_{false};
    std::atomic<uint64_t> forwarded_{0};
    std::mutex mutex_;
    std::condition_variable done_cv_;
    bool done_ = false;
};

// A ping on `raw`'s connection, so the server knows whose it is.
void ping_on(RawPeer& raw) {
    raw.send(net::encode_request({1, net::PingRequest{}, {}}));
    std::vector<std::string> storage;
    auto pong = raw.receive(storage);
    REQUIRE(pong.has_value());
    REQUIRE(std::holds_alternative<net::PongReply>(pong->body));
}

Result<net::UploadResult> publish_model(test::ServerFixture& server, const test::Peer& peer,
                                        const std::filesystem::path& model_dir) {
    auto manifest = util::read_file(model_dir / "manifest.json", 1 << 20);
    auto weights = util::read_file(model_dir / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    auto b = bundle::sign_bundle(*manifest, *weights, peer.identity.signing_secret,
                                 peer.identity.public_identity.signing_key, peer.name,
                                 test::g_next_published_at += 1000);
    REQUIRE(b.ok());
    return test::publish_bundle(
        server, peer, test::SignedBundle{b->style, b->manifest, b->signature, b->weights});
}

// The transfer-reply records of the log.
std::vector<audit::Record> transfer_replies(const test::ServerFixture& server) {
    std::vector<audit::Record> out;
    for (const audit::Record& r : records(server)) {
        if (r.entry.kind == "transfer-reply") out.push_back(r);
    }
    return out;
}

// A server with the real transfer service over one walk model "stomp", one worker.
struct TransferServer {
    test::TempDir dir;
    test::ServerFixture server;
    test::Peer site = server.add_peer("clinic-a", coord::Role::kSite);
    test::Peer viewer = server.add_peer("viewer", coord::Role::kClient);
    coord::Registry registry{coord::StorePaths{server.store()}.models()};
    coord::TransferService transfers{registry, 2};
    std::atomic<int> transfers_started{0};  // calls of the server's TransferHandler
    // A latch in the transfer's step check (TransferControl::interrupted runs after every
    // diffusion step), for a test that hangs up mid-transfer. When the check numbered `pause_at`
    // comes, the transfer waits there until the server has cancelled it (the client's
    // disconnect seen), then that check passes anyway: the worst case, a disconnect seen just
    // after a check, so one more step runs. The checks from then on are counted.
    std::mutex latch_mutex;
    std::condition_variable latch_cv;
    int pause_at = -1;                      // the check to pause at; -1: none
    bool paused = false;                    // the transfer waits at that check
    int checks = 0;                         // checks of the paused transfer so far
    std::optional<StatusCode> cancel_seen;  // what the server's check said while it waited
    int checks_after_cancel = 0;            // checks after it was cancelled
    std::optional<StatusCode> stopped_by;   // the first of those that stopped the transfer
    // Called with each step check's number (every transfer's, from 1) before the server's own
    // check runs, for a test that steps a util::ManualClock at a chosen diffusion step.
    std::function<void(int check)> before_check;
    int checks_seen = 0;               // step checks of every transfer so far
    std::optional<int> first_stop_at;  // the first of them at which the server's check said stop

    Status step_check(const std::function<Status()>& inner) {
        std::unique_lock lock(latch_mutex);
        ++checks_seen;
        if (before_check) before_check(checks_seen);
        if (stopped_by || pause_at < 0) {
            Status stop = inner ? inner() : Status();
            if (!stop.ok() && !first_stop_at) first_stop_at = checks_seen;
            return stop;
        }
        if (cancel_seen) {
            ++checks_after_cancel;
            Status stop = inner ? inner() : Status();
            if (!stop.ok()) stopped_by = stop.code();
            return stop;
        }
        if (++checks < pause_at) return inner ? inner() : Status();
        paused = true;
        latch_cv.notify_all();
        // Not a timing decision: only a server that never cancels reaches the guard (and fails).
        const auto guard = std::chrono::steady_clock::now() + 60s;
        Status stop;
        while ((stop = inner ? inner() : Status()).ok() &&
               std::chrono::steady_clock::now() < guard) {
            lock.unlock();
            std::this_thread::sleep_for(5ms);
            lock.lock();
        }
        cancel_seen = stop.ok() ? StatusCode::kOk : stop.code();
        return {};
    }

    explicit TransferServer(std::function<void(coord::ServerOptions&)> limits = {}) {
        server.start_options = std::move(limits);
        server.start(
            coord::make_bundle_validator(),
            [this](const net::TransferRequest& request, std::string_view bvh,
                   const coord::RegistryEntry& from, const coord::RegistryEntry& to,
                   const coord::TransferControl& control) {
                coord::TransferControl latched = control;
                latched.interrupted = [this, inner = control.interrupted]() {
                    return step_check(inner);
                };
                ++transfers_started;
                return transfers.run(request, bvh, from, to, latched);
            },
            /*workers=*/1, /*transfer_queue=*/4);
        test::write_walk_model(dir / "stomp", "stomp", 1);
        REQUIRE(publish_model(server, site, dir / "stomp").ok());
    }
};

net::TransferRequest stomp_to_stomp(int64_t steps) {
    net::TransferRequest request;
    request.from_style = "stomp";
    request.to_style = "stomp";
    request.method = "vanilla";
    request.steps = steps;
    return request;
}

}  // namespace

TEST_CASE("security: a motion over the frame or duration limit is refused naming the limit",
          "[coordinator][security][limits]") {
    TransferServer t([](coord::ServerOptions& options) {
        options.limits.max_transfer_frames = 200;
        options.limits.max_motion_seconds = 60;
    });
    auto client = t.server.client(t.viewer);
    auto too_long = client.call(stomp_to_stomp(2), test::walk_bvh(300), 30s, false);
    REQUIRE_FALSE(too_long.ok());
    CHECK(too_long.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(too_long.status().message(), Catch::Contains("max_transfer_frames = 200"));

    // 1 fps: 100 frames are 100 s, 3000 frames once resampled to 30 fps.
    std::string slow = test::walk_bvh(100);
    auto at = slow.find("Frame Time:");
    REQUIRE(at != std::string::npos);
    slow.replace(at, slow.find('\n', at) - at, "Frame Time: 1.0");
    auto too_slow = client.call(stomp_to_stomp(2), slow, 30s, false);
    REQUIRE_FALSE(too_slow.ok());
    CHECK_THAT(too_slow.status().message(), Catch::Contains("max_motion_seconds = 60.0 s"));

    // Within the limits it runs.
    auto fine = client.call(stomp_to_stomp(2), test::walk_bvh(150), 60s, false);
    REQUIRE(fine.ok());
    REQUIRE(t.server.stop().ok());
    // The two over the limits were refused as requests; only the third became a transfer.
    auto replies = transfer_replies(t.server);
    REQUIRE(replies.size() == 1);
    CHECK(replies[0].entry.decision == "sent");
}

namespace {

// A BVH text with the header of a `header_frames`-frame walk and `lines` frame lines that are
// not numbers: parsing it fails at its first frame, reading its header and counting its lines
// does not.
std::string unparsable_frames(int header_frames, int lines) {
    std::string text = test::walk_bvh(header_frames);
    const size_t at = text.find("Frame Time:");
    REQUIRE(at != std::string::npos);
    text.resize(text.find('\n', at) + 1);
    for (int i = 0; i < lines; ++i) text += "not a frame\n";
    return text;
}

}  // namespace

TEST_CASE("security: a motion over a limit is refused before it is parsed, queued or run",
          "[coordinator][security][limits]") {
    TransferServer t([](coord::ServerOptions& options) {
        options.limits.max_transfer_frames = 200;
        options.limits.max_motion_seconds = 60;
    });
    auto client = t.server.client(t.viewer);
    // Refused naming the limit, not the first frame line the parser would have choked on.
    auto frames = client.call(stomp_to_stomp(2), unparsable_frames(150, 300), 30s, false);
    REQUIRE_FALSE(frames.ok());
    CHECK(frames.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(frames.status().message(), Catch::Contains("max_transfer_frames = 200") &&
                                              Catch::Contains("300 frames at 30.0 fps"));
    auto seconds = client.call(stomp_to_stomp(2), unparsable_frames(150, 2000), 30s, false);
    REQUIRE_FALSE(seconds.ok());
    CHECK_THAT(seconds.status().message(), Catch::Contains("max_motion_seconds = 60.0 s"));
    // On the server's loop: no transfer was handed to a worker, no model loaded.
    CHECK(t.transfers_started == 0);
    CHECK(t.transfers.cache().size() == 0);
    // The service itself (what a remote worker runs) refuses it before parsing or loading too.
    auto entries = t.registry.scan();
    REQUIRE(entries.ok());
    REQUIRE(entries->size() == 1);
    coord::TransferControl control;
    control.max_transfer_frames = 200;
    auto direct = t.transfers.run(stomp_to_stomp(2), unparsable_frames(150, 300), entries->at(0),
                                  entries->at(0), control);
    REQUIRE_FALSE(direct.ok());
    CHECK_THAT(direct.status().message(), Catch::Contains("max_transfer_frames = 200"));
    CHECK(t.transfers.cache().size() == 0);
    REQUIRE(t.server.stop().ok());
    int refused = 0;
    for (const audit::Record& r : records(t.server)) {
        CHECK(r.entry.kind != "transfer-reply");
        if (r.entry.kind != "transfer") continue;
        CHECK(r.entry.decision == "refused");
        CHECK_THAT(r.entry.reason, Catch::Contains("max_"));
        ++refused;
    }
    CHECK(refused == 2);
}

TEST_CASE("security: a transfer past its deadline stops with a timeout naming the limit",
          "[coordinator][security][limits]") {
    // The server's time stands still while the transfer runs, until the third step check (the
    // start, then two diffusion steps) moves it just past the deadline: that check, and no
    // earlier one, stops the transfer, however fast or loaded the machine is.
    util::ManualClock clock;
    TransferServer t([&clock](coord::ServerOptions& options) {
        options.limits.transfer_deadline = std::chrono::milliseconds(300);
        options.clock = &clock;
    });
    t.before_check = [&clock](int check) {
        if (check == 3) clock.advance(std::chrono::milliseconds(301));
    };
    auto reply =
        t.server.client(t.viewer).call(stomp_to_stomp(1000), test::walk_bvh(600), 120s, false);
    REQUIRE_FALSE(reply.ok());
    CHECK(reply.status().code() == StatusCode::kUnavailable);  // "busy": try again smaller
    CHECK_THAT(reply.status().message(), Catch::Contains("transfer_deadline = 0.3 s"));
    {
        std::lock_guard lock(t.latch_mutex);
        REQUIRE(t.first_stop_at.has_value());
        CHECK(*t.first_stop_at == 3);
        CHECK(t.checks_seen == 3);  // the stop ended it: no diffusion step ran after it
    }
    REQUIRE(t.server.stop().ok());
    auto replies = transfer_replies(t.server);
    REQUIRE(replies.size() == 1);
    CHECK(replies[0].entry.detail.at("error").as_string() == "timeout");
}

TEST_CASE("security: a client that disconnects mid-transfer frees its worker within one step",
          "[coordinator][security][limits]") {
    TransferServer t;
    {
        std::lock_guard lock(t.latch_mutex);
        t.pause_at = 4;  // the start, then 3 steps of inversion
    }
    auto gone = std::make_unique<RawPeer>(t.viewer, t.server);
    gone->send(net::encode_request({7, stomp_to_stomp(1000), test::walk_bvh(600)}));
    {
        std::unique_lock lock(t.latch_mutex);
        REQUIRE(t.latch_cv.wait_for(lock, 60s, [&] { return t.paused; }));
    }
    gone.reset();  // the client hangs up while its transfer runs
    // The only worker is free again: the next client's transfer runs to the end.
    auto next = t.server.client(t.viewer).call(stomp_to_stomp(2), test::walk_bvh(150), 120s, false);
    REQUIRE(next.ok());
    REQUIRE(t.server.stop().ok());
    {
        std::lock_guard lock(t.latch_mutex);
        // The server cancelled it for the disconnect (not its deadline) ...
        REQUIRE(t.cancel_seen.has_value());
        CHECK(*t.cancel_seen == StatusCode::kCancelled);
        // ... and, cancelled just after a check, it ran exactly one more diffusion step: the
        // check after that step stopped it.
        CHECK(t.checks_after_cancel == 1);
        REQUIRE(t.stopped_by.has_value());
        CHECK(*t.stopped_by == StatusCode::kCancelled);
    }
    auto replies = transfer_replies(t.server);
    REQUIRE(replies.size() == 2);
    CHECK(replies[0].entry.decision == "failed");
    CHECK(replies[0].entry.detail.at("error").as_string() == "cancelled");
    CHECK(replies[1].entry.decision == "sent");
}

TEST_CASE("security: a message over the byte cap is refused and its connection dropped",
          "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [](coord::ServerOptions& options) {
        // The refusal after receipt; the bound on a message still arriving is tested below.
        options.limits.max_unread_bytes = 1ull << 30;
        options.limits.max_unread_bytes_total = 1ull << 30;
    };
    server.start();
    RawPeer raw(site, server);
    REQUIRE(raw.wait_event(ZMQ_EVENT_HANDSHAKE_SUCCEEDED, 10s));
    // 16 frames of 4 MiB (examples/federation_bench --attack sends 64 of 8 MiB).
    std::vector<std::string> frames = net::encode_request({9, net::PingRequest{}, {}});
    const std::string big(4u << 20, 'x');
    for (int i = 0; i < 16; ++i) frames.push_back(big);
    raw.send(frames);
    std::vector<std::string> storage;
    auto reply = raw.receive(storage);
    REQUIRE(reply.has_value());
    CHECK(reply->id == 9);
    const auto* error = std::get_if<net::ErrorReply>(&reply->body);
    REQUIRE(error != nullptr);
    CHECK_THAT(error->message, Catch::Contains("max_message_bytes"));
    CHECK(raw.wait_event(ZMQ_EVENT_DISCONNECTED, 10s));
    // The peer itself may come back with ordinary messages.
    REQUIRE(server.client(site).ping().ok());
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: a key's connections count from the handshake, silent ones too",
          "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.max_connections_per_key = 2;
    };
    server.start();
    // Two connections that finish their handshake and never send a message.
    std::vector<std::unique_ptr<RawPeer>> silent;
    for (int i = 0; i < 2; ++i) {
        silent.push_back(std::make_unique<RawPeer>(site, server));
        REQUIRE(silent.back()->wait_event(ZMQ_EVENT_HANDSHAKE_SUCCEEDED, 30s));
    }
    // The third handshake of the key is refused for now (ZAP 500), before it can send anything.
    auto third = std::make_unique<RawPeer>(site, server);
    uint32_t zap_status = 0;
    REQUIRE(third->wait_event(ZMQ_EVENT_HANDSHAKE_FAILED_AUTH, 30s, &zap_status));
    CHECK(zap_status == 500);
    // The protocol client says which limit it met.
    auto refused = server.client(site).ping();
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(refused.status().message(), Catch::Contains("max_connections_per_key"));
    // The two work.
    std::vector<std::string> storage;
    for (size_t i = 0; i < silent.size(); ++i) {
        silent[i]->send(net::encode_request({i + 1, net::PingRequest{}, {}}));
        auto pong = silent[i]->receive(storage);
        REQUIRE(pong.has_value());
        CHECK(std::holds_alternative<net::PongReply>(pong->body));
    }
    // Once one hangs up, a new connection of the key gets in. (libzmq 4.3 does not retry a
    // handshake the server refused with an ERROR command, so the refused peer stays out; a
    // client connects anew. The server may see the hang-up after the next handshake: retry.)
    third.reset();
    silent[0].reset();
    bool admitted = false;
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (!admitted && std::chrono::steady_clock::now() < deadline) {
        admitted = server.client(site).ping().ok();
        if (!admitted) std::this_thread::sleep_for(50ms);
    }
    CHECK(admitted);
    silent.clear();
    REQUIRE(server.stop().ok());
    // The refused handshakes cost no record each: they are in the summary, by reason.
    bool summarized = false;
    for (const audit::Record& r : records(server)) {
        if (r.entry.kind != "connect") continue;
        const json::Object& reasons = r.entry.detail.at("reasons").as_object();
        summarized |= reasons.find("max_connections_per_key") != reasons.end();
    }
    CHECK(summarized);
}

TEST_CASE("security: a connection that delivers no message is closed and stops counting",
          "[coordinator][security][limits]") {
    util::ManualClock clock;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [&clock](coord::ServerOptions& options) {
        options.limits.max_connections_per_key = 1;
        options.limits.first_message_timeout = std::chrono::milliseconds(200);
        options.clock = &clock;
    };
    server.start();
    RawPeer silent(site, server, "", /*reconnect=*/false);
    REQUIRE(silent.wait_event(ZMQ_EVENT_HANDSHAKE_SUCCEEDED, 30s));
    // While the server's time stands still the silent connection stays and counts: the key's
    // one connection is taken, so another handshake is refused for now (ZAP 500).
    {
        RawPeer early(site, server, "", /*reconnect=*/false);
        uint32_t zap_status = 0;
        REQUIRE(early.wait_event(ZMQ_EVENT_HANDSHAKE_FAILED_AUTH, 30s, &zap_status));
        CHECK(zap_status == 500);
    }
    // Past first_message_timeout (and the 500 ms between the loop's sweeps) the server closes
    // it: this side never closes it.
    clock.advance(std::chrono::milliseconds(200 + 500 + 1));
    REQUIRE(silent.wait_event(ZMQ_EVENT_DISCONNECTED, 30s));
    // Its admission went with it, so the key's one connection may be another (refused while
    // the admission still counts, libzmq retries the handshake until it does not).
    RawPeer next(site, server);
    REQUIRE(next.wait_event(ZMQ_EVENT_HANDSHAKE_SUCCEEDED, 30s));
    ping_on(next);
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: a revoked key's open connection is closed",
          "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    RawPeer raw(site, server);
    raw.send(net::encode_request({1, net::PingRequest{}, {}}));
    std::vector<std::string> storage;
    REQUIRE(raw.receive(storage).has_value());
    REQUIRE(coord::revoke_site(coord::StorePaths{server.store()}.sites(), "clinic-a").ok());
    CHECK(raw.wait_event(ZMQ_EVENT_DISCONNECTED, 10s));
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: a withdrawn or revoked version leaves listings and its transfers are refused",
          "[coordinator][security][withdraw]") {
    TransferServer t;
    test::write_walk_model(t.dir / "stomp2", "stomp", 2);
    REQUIRE(publish_model(t.server, t.site, t.dir / "stomp2").ok());
    auto client = t.server.client(t.viewer);
    auto listed = [&] {
        auto reply = client.call(net::ListModelsRequest{}, {}, 10s, true);
        REQUIRE(reply.ok());
        std::vector<int64_t> versions;
        for (const auto& m : std::get<net::ModelsReply>(reply->body).models) {
            versions.push_back(m.version);
        }
        return versions;
    };
    REQUIRE(listed() == std::vector<int64_t>{1, 2});

    coord::StorePaths store{t.server.store()};
    REQUIRE(coord::withdraw_model(store, "stomp", 2, "trained on a consent-withdrawn take").ok());
    CHECK(listed() == std::vector<int64_t>{1});
    auto pinned = stomp_to_stomp(2);
    pinned.to_version = 2;
    auto refused = client.call(pinned, test::walk_bvh(150), 60s, false);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("stomp/2 is withdrawn by the operator"));
    CHECK_THAT(refused.status().message(), Catch::Contains("consent-withdrawn take"));
    auto latest = client.call(stomp_to_stomp(2), test::walk_bvh(150), 60s, false);
    REQUIRE(latest.ok());
    CHECK(std::get<net::TransferReply>(latest->body).to_version == 1);  // the latest left

    // Revoking the site withdraws all its versions.
    REQUIRE(coord::revoke_site(store.sites(), "clinic-a").ok());
    CHECK(listed().empty());
    auto gone = client.call(stomp_to_stomp(2), test::walk_bvh(150), 60s, false);
    REQUIRE_FALSE(gone.ok());
    CHECK_THAT(gone.status().message(), Catch::Contains("all its versions are withdrawn"));
    pinned.from_version = 1;
    pinned.to_version = 1;
    auto pinned_gone = client.call(pinned, test::walk_bvh(150), 60s, false);
    REQUIRE_FALSE(pinned_gone.ok());
    CHECK_THAT(pinned_gone.status().message(), Catch::Contains("its site 'clinic-a' was revoked"));
    REQUIRE(t.server.stop().ok());

    bool recorded = false;
    for (const audit::Record& r : records(t.server)) {
        recorded |= r.entry.kind == "models-withdraw" && r.entry.detail.at("version").as_int() == 2;
    }
    CHECK(recorded);
    // Withdrawing again, or what does not exist, is a clear error.
    auto again = coord::withdraw_model(store, "stomp", 2, "again");
    REQUIRE_FALSE(again.ok());
    CHECK_THAT(again.status().message(), Catch::Contains("already withdrawn"));
    CHECK(coord::withdraw_model(store, "stomp", 9, "x").status().code() == StatusCode::kNotFound);
}

TEST_CASE("security: a version number recorded in the audit log is never given again",
          "[coordinator][security][withdraw]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 2)).ok());
    REQUIRE(server.stop().ok());
    // An operator deletes version 2 by hand; its commit record stays in the log.
    std::filesystem::remove_all(coord::StorePaths{server.store()}.models() / "stomp" / "2");
    server.start(coord::make_bundle_validator());
    auto third =
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 3));
    REQUIRE(third.ok());
    CHECK(third->receipt.version == 3);
    REQUIRE(server.stop().ok());
}

TEST_CASE("security: coordinator models withdraw takes effect on a running server",
          "[coordinator][security][withdraw][cli]") {
    TransferServer t;
    auto coordinator = [&](std::vector<std::string> args) {
        args.insert(args.begin(), test::executable("coordinator").string());
        return test::run_process(args);
    };
    const std::string store = t.server.store().string();
    auto usage =
        coordinator({"models", "withdraw", "--store", store, "--style", "stomp", "--reason", "x"});
    CHECK(usage.exit_code == 2);
    CHECK_THAT(usage.err, Catch::Contains("--version V is required"));
    auto missing = coordinator({"models", "withdraw", "--store", store, "--style", "stomp",
                                "--version", "7", "--reason", "x"});
    CHECK(missing.exit_code == 1);
    CHECK_THAT(missing.err, Catch::Contains("no model stomp/7 in the registry"));
    auto done = coordinator({"models", "withdraw", "--store", store, "--style", "stomp",
                             "--version", "1", "--reason", "site asked\x01 to withdraw \xff"});
    REQUIRE(done.exit_code == 0);
    CHECK_THAT(done.out, Catch::Contains("withdrew stomp/1"));
    auto listed = t.server.client(t.viewer).call(net::ListModelsRequest{}, {}, 10s, true);
    REQUIRE(listed.ok());
    CHECK(std::get<net::ModelsReply>(listed->body).models.empty());
    REQUIRE(t.server.stop().ok());
    // The reason was cleaned before it reached the file and the log.
    auto withdrawn = coord::read_withdrawals(coord::withdrawals_path(coord::StorePaths{store}));
    REQUIRE(withdrawn.ok());
    REQUIRE(withdrawn->withdrawn.size() == 1);
    CHECK(withdrawn->withdrawn[0].reason == "site asked? to withdraw ?");
}

TEST_CASE("security: staging is bounded in total and abandoned uploads are swept on a timer",
          "[coordinator][security][limits][staging]") {
    test::ServerFixture server;
    auto a = server.add_peer("clinic-a", coord::Role::kSite);
    auto b = server.add_peer("clinic-b", coord::Role::kSite);
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.max_staging_bytes = 3u << 20;
        options.limits.upload_sweep_interval = std::chrono::milliseconds(100);
    };
    server.start();
    auto begin = [](const std::string& style, uint64_t weights_bytes) {
        net::PublishBeginRequest r;
        r.style = style;
        r.manifest_bytes = 1000;
        r.weights_bytes = weights_bytes;
        r.sha256 = util::sha256_hex(style);
        return r;
    };
    auto client_a = server.client(a);
    auto client_b = server.client(b);
    REQUIRE(client_a.call(begin("stomp", 2u << 20), {}, 10s, true).ok());
    // Each site stages one upload; together they may not pass max_staging_bytes.
    const auto uploads = coord::StorePaths{server.store()}.uploads();
    auto full = client_b.call(begin("glide", 2u << 20), {}, 10s, true);
    REQUIRE_FALSE(full.ok());
    CHECK(full.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(full.status().message(), Catch::Contains("max_staging_bytes = 3145728"));
    REQUIRE(client_b.call(begin("glide", 512u << 10), {}, 10s, true).ok());

    // clinic-a abandons its upload: once older than upload_max_age_hours the running server's
    // sweep removes it, with no restart, and clinic-b's large upload fits.
    size_t aged = 0;
    for (const auto& entry : std::filesystem::directory_iterator(uploads)) {
        auto plan = util::read_file(entry.path() / "plan.json", 1 << 16);
        REQUIRE(plan.ok());
        if (plan->find("clinic-a") == std::string::npos) continue;
        std::filesystem::last_write_time(
            entry.path() / "plan.json",
            std::filesystem::file_time_type::clock::now() - std::chrono::hours(24 * 365));
        ++aged;
    }
    REQUIRE(aged == 1);
    auto deadline = std::chrono::steady_clock::now() + 20s;
    auto count = [&] {
        size_t n = 0;
        for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(uploads)) ++n;
        return n;
    };
    while (count() != 1 && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(50ms);
    }
    CHECK(count() == 1);  // clinic-b's stays
    CHECK(client_b.call(begin("glide", 2u << 20), {}, 10s, true).ok());
    REQUIRE(server.stop().ok());
}

namespace {

// This process's peak resident set (VmHWM), MiB. Each test case runs as its own process
// (catch_discover_tests), so this is the peak of this test: server and peer.
double peak_rss_mib() {
    std::ifstream file("/proc/self/status");  // procfs files have no size to read ahead of
    std::string line;
    while (std::getline(file, line)) {
        if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
    }
    FAIL("no VmHWM in /proc/self/status");
    return 0;
}

}  // namespace

namespace {

// Sends one message of a header and 64 frames of 8 MiB: one 8 MiB buffer sent 64 times without
// copies, so the sending side adds ~8 MiB and what the peak shows beyond that is the server's.
const std::string& send_64_frames_of_8_mib(RawPeer& raw) {
    static const std::string kFrame(8u << 20, 'x');
    const std::string header = net::encode_request({9, net::PingRequest{}, {}})[0];
    raw.socket.send(zmq::buffer(header), zmq::send_flags::sndmore);
    for (int i = 0; i < 64; ++i) {
        zmq::message_t frame(const_cast<char*>(kFrame.data()), kFrame.size(), nullptr);
        raw.socket.send(frame, i + 1 < 64 ? zmq::send_flags::sndmore : zmq::send_flags::none);
    }
    return kFrame;
}

}  // namespace

TEST_CASE(
    "security: a message of 64 frames of 8 MiB from a registered key is dropped in bounded memory",
    "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start();
    RawPeer raw(site, server);
    ping_on(raw);
    const std::string& frame = send_64_frames_of_8_mib(raw);
    CHECK(raw.wait_event(ZMQ_EVENT_DISCONNECTED, 120s));
    CHECK(peak_rss_mib() < 1024.0);
    REQUIRE(server.client(site).ping().ok());
    REQUIRE(server.stop().ok());
    // Dropped while it arrived (max_unread_bytes, the default of 2 messages), or - on a loop
    // that did not get to look in time - refused once whole (max_message_bytes); either is on
    // record, without the frames' bytes.
    bool cut = false;
    bool refused_whole = false;
    for (const audit::Record& r : records(server)) {
        cut |= r.entry.kind == "connection" && r.entry.decision == "refused" &&
               r.entry.peer == "clinic-a" &&
               r.entry.reason.find("max_unread_bytes") != std::string::npos;
        refused_whole |= r.entry.kind == "malformed" && r.entry.decision == "refused" &&
                         r.entry.size > 64ull * frame.size();
    }
    INFO("cut while arriving: " << cut << ", refused once whole: " << refused_whole);
    CHECK((cut || refused_whole));
}

TEST_CASE("security: a message larger than max_unread_bytes is cut off before it has arrived",
          "[coordinator][security][limits]") {
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [](coord::ServerOptions& options) {
        options.limits.max_message_bytes = 1u << 20;
        options.limits.max_unread_bytes = 1u << 20;
    };
    server.start();
    // The 512 MiB message goes through a relay that passes 32 MiB of it: it can never be whole
    // at the server, which cannot refuse it as a whole message; only the bound on unread bytes
    // can end the connection, at whatever turn of the server's loop looks first (no race: the
    // server has all the time it needs, nothing more arrives).
    constexpr uint64_t kPassed = 32u << 20;
    CappedRelay relay(server.endpoint(), kPassed);
    RawPeer raw(site, server, relay.endpoint(), /*reconnect=*/false);
    ping_on(raw);
    send_64_frames_of_8_mib(raw);
    REQUIRE(relay.wait_done(120s));  // a guard: only a server that never cuts gets there
    CHECK(relay.server_closed());
    CHECK(relay.forwarded() <= kPassed);
    CHECK(raw.wait_event(ZMQ_EVENT_DISCONNECTED, 30s));
    // Whole messages up to the bound still pass on a new connection.
    auto client = server.client(site);
    REQUIRE(client.ping().ok());
    REQUIRE(server.stop().ok());
    bool cut = false;
    bool refused_whole = false;
    for (const audit::Record& r : records(server)) {
        if (r.entry.kind == "connection" && r.entry.decision == "refused" &&
            r.entry.peer == "clinic-a") {
            cut = true;
            CHECK_THAT(r.entry.reason, Catch::Contains("max_unread_bytes = 1048576"));
            // Unread bytes as the server counted them: more than the bound, at most what passed.
            CHECK(r.entry.size > (1u << 20));
            CHECK(r.entry.size <= kPassed);
        }
        refused_whole |= r.entry.kind == "malformed";
    }
    CHECK(cut);
    CHECK_FALSE(refused_whole);
}
