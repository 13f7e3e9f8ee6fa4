// End to end on 127.0.0.1: `coordinator serve` as its own process, three sites publishing with
// `site_trainer publish`, a client transferring remotely, and every fault case against the
// running server; then `kill -9` during an upload.
#include <signal.h>
#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <fstream>
#include <random>
#include <thread>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/diffusion/transfer.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/net/identity.h"
#include "common/net/statements.h"
#include "common/net/transport.h"
#include "common/net/uploader.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/client/remote_transfer.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/process.h"
#include "tests/coordinator/federation/walk_models.h"
#include "tests/test_support.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

test::ProcessResult run(const std::string& program, std::vector<std::string> args) {
    args.insert(args.begin(), test::executable(program).string());
    return test::run_process(args);
}

// A deployment in a scratch directory: a store, keys of its peers, the serve process.
class Deployment {
public:
    Deployment() : store_(dir_ / "store") {
        auto init = run("coordinator", {"init", "--store", store_.string()});
        REQUIRE(init.exit_code == 0);
        auto key = net::read_public_identity(coord::StorePaths{store_}.public_key());
        REQUIRE(key.ok());
        coordinator_key_ = *key;
    }
    ~Deployment() { serve_.reset(); }

    // `site_trainer keygen` + `coordinator sites add`; returns the key directory.
    std::filesystem::path add(const std::string& name, const std::string& role) {
        auto keys = dir_ / ("keys-" + name);
        REQUIRE(run("site_trainer", {"keygen", "--out", keys.string()}).exit_code == 0);
        auto added = run("coordinator", {"sites", "add", "--store", store_.string(), "--name", name,
                                         "--pub", (keys / "site.pub").string(), "--role", role});
        INFO(added.err);
        REQUIRE(added.exit_code == 0);
        return keys;
    }

    void serve(const std::string& bind = "tcp://127.0.0.1:0") {
        std::filesystem::remove(coord::StorePaths{store_}.serve_endpoint());
        serve_ = std::make_unique<test::BackgroundProcess>(
            std::vector<std::string>{test::executable("coordinator").string(), "serve", "--store",
                                     store_.string(), "--bind", bind, "--workers", "2"},
            dir_.path());
        auto endpoint = test::wait_for_line(coord::StorePaths{store_}.serve_endpoint(), 30s);
        INFO(serve_->err());
        REQUIRE(endpoint.has_value());
        endpoint_ = *endpoint;
    }

    test::BackgroundProcess& process() { return *serve_; }

    net::Client client(const std::filesystem::path& keys) const {
        auto identity = net::read_secret_identity(keys / "site.key");
        REQUIRE(identity.ok());
        net::ClientOptions options;
        options.endpoint = endpoint_;
        options.identity = *identity;
        options.coordinator_curve_public = coordinator_key_.curve_public;
        options.connect_timeout = 10s;
        return net::Client(options);
    }

    test::ProcessResult publish(const std::filesystem::path& model,
                                const std::filesystem::path& keys) {
        return run("site_trainer",
                   {"publish", "--model", model.string(), "--key", (keys / "site.key").string(),
                    "--coordinator", endpoint_, "--coordinator-key",
                    coord::StorePaths{store_}.public_key().string(), "--json"});
    }

    std::vector<coord::RegistryEntry> models() const {
        auto entries = coord::Registry(coord::StorePaths{store_}.models()).scan();
        REQUIRE(entries.ok());
        return *entries;
    }

    std::vector<audit::Record> records() const {
        auto report = audit::verify_log(coord::StorePaths{store_}.audit_log(), true);
        REQUIRE(report.ok());
        INFO(report->problem);
        REQUIRE(report->ok);
        return report->parsed;
    }

    const test::TempDir& dir() const { return dir_; }
    const std::filesystem::path& store() const { return store_; }
    const std::string& endpoint() const { return endpoint_; }
    const net::PublicIdentity& coordinator_key() const { return coordinator_key_; }

private:
    test::TempDir dir_{"sbfedint"};
    std::filesystem::path store_;
    net::PublicIdentity coordinator_key_;
    std::unique_ptr<test::BackgroundProcess> serve_;
    std::string endpoint_;
};

struct Bundle {
    std::string style;
    std::string manifest;
    std::string signature;
    std::string weights;
};

// published_at of crafted bundles: now, and strictly increasing.
int64_t g_published_at = 0;
int64_t next_published_at() {
    int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
    g_published_at = std::max(g_published_at + 1, now);
    return g_published_at;
}

// What a hostile site could send: a bundle built from `model_dir`, then changed by `edit` (which
// may change the manifest: it is re-signed with the site's key afterwards).
Bundle crafted(const std::filesystem::path& model_dir, const std::filesystem::path& keys,
               const std::string& site, const std::function<void(Bundle&)>& edit = {}) {
    auto identity = net::read_secret_identity(keys / "site.key");
    REQUIRE(identity.ok());
    auto manifest = util::read_file(model_dir / "manifest.json", 1 << 20);
    auto weights = util::read_file(model_dir / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    auto parsed = model::parse_manifest(*manifest);
    REQUIRE(parsed.ok());
    parsed->site = site;
    parsed->published_at = next_published_at();
    Bundle b{parsed->style, model::serialize_manifest(*parsed), "", *weights};
    if (edit) edit(b);
    auto signature = bundle::ed25519_sign(identity->signing_secret, b.manifest);
    REQUIRE(signature.ok());
    b.signature.assign(reinterpret_cast<const char*>(signature->data()), 64);
    return b;
}

std::string fix_digest(const std::string& manifest, const std::string& weights) {
    auto parsed = model::parse_manifest(manifest);
    REQUIRE(parsed.ok());
    parsed->weights_sha256 = util::sha256_hex(weights);
    return model::serialize_manifest(*parsed);
}

Result<net::UploadResult> upload(const Deployment& d, const std::filesystem::path& keys,
                                 const Bundle& b, size_t chunk = net::kChunkBytes,
                                 std::function<void(uint64_t, uint64_t)> progress = {}) {
    auto client = d.client(keys);
    net::UploadOptions options;
    options.chunk_bytes = chunk;
    options.request_timeout = 30s;
    options.progress = std::move(progress);
    return net::upload_bundle(client, b.style, b.manifest, b.signature, b.weights,
                              d.coordinator_key().signing_key, options);
}

}  // namespace

TEST_CASE("federation: three sites publish, a client transfers remotely, every fault is refused",
          "[coordinator][federation][integration]") {
    Deployment d;
    auto a = d.add("clinic-a", "site");
    auto b = d.add("clinic-b", "site");
    auto c = d.add("clinic-c", "site");
    auto viewer = d.add("viewer", "client");
    d.serve();

    // Three sites publish their style with the real command.
    struct SiteModel {
        std::filesystem::path keys;
        std::string site;
        std::string style;
        std::filesystem::path model;
    };
    std::vector<SiteModel> sites = {{a, "clinic-a", "stomp", d.dir() / "model-stomp"},
                                    {b, "clinic-b", "glide", d.dir() / "model-glide"},
                                    {c, "clinic-c", "shuffle", d.dir() / "model-shuffle"}};
    uint64_t seed = 10;
    for (const auto& s : sites) {
        test::write_walk_model(s.model, s.style, seed++);
        auto published = d.publish(s.model, s.keys);
        INFO(published.err);
        REQUIRE(published.exit_code == 0);
        auto receipt = json::parse(published.out);
        REQUIRE(receipt.ok());
        CHECK(receipt->find("style")->as_string() == s.style);
        CHECK(receipt->find("version")->as_int() == 1);
        CHECK(receipt->find("site")->as_string() == s.site);
        auto verify =
            run("coordinator", {"audit", "verify", "--store", d.store().string(), "--expect",
                                std::to_string(receipt->find("audit_seq")->as_int()) + ":" +
                                    receipt->find("audit_hash")->as_string()});
        CHECK(verify.exit_code == 0);
    }
    REQUIRE(d.models().size() == 3);

    // The client transfers remotely; the result is the local transfer's, bit for bit.
    std::string motion = test::walk_bvh(90);
    coord::RemoteTransferOptions remote;
    remote.endpoint = d.endpoint();
    remote.key = viewer / "site.key";
    remote.coordinator_key = coord::StorePaths{d.store()}.public_key();
    remote.request.from_style = "stomp";
    remote.request.to_style = "glide";
    remote.request.method = "kmcg";
    remote.request.steps = 8;
    remote.request.keyframes = 5;
    remote.request.seed = 3;
    auto transferred = coord::remote_transfer(remote, motion);
    REQUIRE(transferred.ok());
    CHECK(transferred->from_version == 1);
    CHECK(transferred->to_version == 1);
    {
        auto source = model::load_model_dir(coord::StorePaths{d.store()}.models() / "stomp" / "1");
        auto target = model::load_model_dir(coord::StorePaths{d.store()}.models() / "glide" / "1");
        REQUIRE(source.ok());
        REQUIRE(target.ok());
        diffusion::TransferOptions options;
        options.method = diffusion::TransferMethod::kKmcg;
        options.steps = 8;
        options.keyframes = 5;
        options.seed = 3;
        auto input = motion::parse_bvh(motion, "walk");
        REQUIRE(input.ok());
        auto local = diffusion::transfer_motion(
            {"stomp", source->denoiser, &source->layout, &source->standardization},
            {"glide", target->denoiser, &target->layout, &target->standardization}, *input,
            options);
        REQUIRE(local.ok());
        auto local_text = motion::format_bvh(*local);
        REQUIRE(local_text.ok());
        CHECK(transferred->bvh == *local_text);
    }
    // A site may not request transfers, and the wrong style is named.
    auto as_site = remote;
    as_site.key = a / "site.key";
    auto refused_role = coord::remote_transfer(as_site, motion);
    REQUIRE_FALSE(refused_role.ok());
    CHECK_THAT(refused_role.status().message(), Catch::Contains("--role client"));
    auto unknown = remote;
    unknown.request.to_style = "tango";
    auto refused_style = coord::remote_transfer(unknown, motion);
    REQUIRE_FALSE(refused_style.ok());
    CHECK_THAT(refused_style.status().message(), Catch::Contains("no model of style 'tango'"));

    // Every fault case: refused with the reason in the reply and in the audit log, nothing stored.
    auto refused_with = [&](const Result<net::UploadResult>& result, const std::string& reason) {
        INFO("expected refusal: " << reason);
        REQUIRE_FALSE(result.ok());
        CHECK_THAT(result.status().message(), Catch::Contains(reason));
        auto all = d.records();
        bool recorded = false;
        for (auto it = all.rbegin(); it != all.rend() && !recorded; ++it) {
            recorded = it->entry.decision == "refused" &&
                       it->entry.reason.find(reason) != std::string::npos;
        }
        CHECK(recorded);
        CHECK(d.models().size() == 3);
        CHECK(std::filesystem::is_empty(coord::StorePaths{d.store()}.uploads()));
    };
    const auto& stomp = sites[0];
    refused_with(upload(d, a,
                        crafted(stomp.model, a, "clinic-a",
                                [](Bundle& x) { x.weights[x.weights.size() / 2] ^= 0x20; })),
                 "differs from the manifest's weights_sha256");
    {
        auto flipped = crafted(stomp.model, a, "clinic-a");
        flipped.manifest[flipped.manifest.size() / 3] ^= 0x02;  // after signing
        refused_with(upload(d, a, flipped), "manifest.sig does not verify");
    }
    refused_with(upload(d, a,
                        crafted(stomp.model, a, "clinic-a",
                                [](Bundle& x) {
                                    auto manifest = model::parse_manifest(x.manifest);
                                    REQUIRE(manifest.ok());
                                    auto tensors = bundle::deserialize_tensors(x.weights);
                                    REQUIRE(tensors.ok());
                                    (*tensors)["exfiltrated.clip"] = torch::randn({150, 3});
                                    x.weights = *bundle::serialize_tensors(*tensors);
                                    x.manifest = fix_digest(x.manifest, x.weights);
                                })),
                 "unexpected tensor 'exfiltrated.clip'");
    refused_with(upload(d, a,
                        crafted(stomp.model, a, "clinic-a",
                                [](Bundle& x) {
                                    auto tensors = bundle::deserialize_tensors(x.weights);
                                    REQUIRE(tensors.ok());
                                    auto& t = tensors->begin()->second;
                                    t = torch::cat({t.flatten(), torch::zeros({4})});
                                    x.weights = *bundle::serialize_tensors(*tensors);
                                    x.manifest = fix_digest(x.manifest, x.weights);
                                })),
                 "has shape");
    refused_with(upload(d, a,
                        crafted(stomp.model, a, "clinic-a",
                                [](Bundle& x) {
                                    x.manifest.insert(x.manifest.find('{') + 1,
                                                      "\n  \"free_text\": \"raw frames follow\",");
                                })),
                 "free_text");
    refused_with(upload(d, b, crafted(stomp.model, b, "clinic-b")), "belongs to site 'clinic-a'");
    {
        // A replay of clinic-a's accepted bundle, byte for byte from the registry.
        auto stored = coord::StorePaths{d.store()}.models() / "stomp" / "1";
        Bundle replay{"stomp", *util::read_file(stored / "manifest.json", 1 << 20),
                      *util::read_file(stored / "manifest.sig", 64),
                      *util::read_file(stored / "weights.safetensors", 1 << 30)};
        refused_with(upload(d, a, replay), "replayed bundle: identical to stomp/1");
    }

    // An unregistered key never reaches the application.
    {
        auto stranger = d.dir() / "keys-stranger";
        REQUIRE(run("site_trainer", {"keygen", "--out", stranger.string()}).exit_code == 0);
        auto rejected = d.client(stranger).ping();
        REQUIRE_FALSE(rejected.ok());
        CHECK(rejected.status().code() == StatusCode::kPermissionDenied);
        auto published = d.publish(sites[0].model, stranger);
        CHECK(published.exit_code == 1);
        CHECK_THAT(published.err, Catch::Contains("refused this key"));
    }

    // A revoked site's next publish is refused.
    REQUIRE(
        run("coordinator", {"sites", "revoke", "--store", d.store().string(), "--name", "clinic-c"})
            .exit_code == 0);
    test::write_walk_model(d.dir() / "model-shuffle-2", "shuffle", 99);
    auto revoked = d.publish(d.dir() / "model-shuffle-2", c);
    CHECK(revoked.exit_code == 1);
    CHECK_THAT(revoked.err, Catch::Contains("refused this key"));
    CHECK(d.models().size() == 3);

    // A thousand malformed or oversized messages, then a valid request succeeds.
    {
        auto identity = net::read_secret_identity(a / "site.key");
        REQUIRE(identity.ok());
        zmq::context_t context(1);
        zmq::socket_t raw(context, zmq::socket_type::dealer);
        raw.set(zmq::sockopt::linger, 0);
        raw.set(zmq::sockopt::curve_serverkey, d.coordinator_key().curve_public);
        raw.set(zmq::sockopt::curve_publickey, identity->public_identity.curve_public);
        raw.set(zmq::sockopt::curve_secretkey, identity->curve_secret);
        raw.connect(d.endpoint());
        std::mt19937 rng(11);
        int answered = 0;
        auto drain = [&](std::chrono::milliseconds wait) {
            zmq::pollitem_t item{raw.handle(), 0, ZMQ_POLLIN, 0};
            if (zmq::poll(&item, 1, wait) <= 0) return false;
            std::vector<zmq::message_t> reply;
            (void)zmq::recv_multipart(raw, std::back_inserter(reply));
            ++answered;
            return true;
        };
        const int total = 1000;
        for (int i = 0; i < total; ++i) {
            std::vector<std::string> frames;
            switch (i % 5) {
                case 0:
                    frames = {std::string(1 + rng() % 200, static_cast<char>(rng()))};
                    break;
                case 1:
                    frames = {R"({"v":1,"kind":"publish-begin","id":1,"style":"stomp"})"};
                    break;
                case 2:
                    frames = {"{}", "a", "b"};
                    break;
                case 3:
                    frames = {std::string(net::kMaxHeaderBytes + 1, ' ')};
                    break;
                default:
                    frames = {R"({"v":1,"kind":"transfer","id":2})", std::string(1000, 'x')};
                    break;
            }
            std::vector<zmq::const_buffer> parts;
            for (const std::string& frame : frames) parts.push_back(zmq::buffer(frame));
            (void)zmq::send_multipart(raw, parts);
            // About 16 replies outstanding at most, as in server_test: the server drops a reply
            // rather than block on a peer that does not read, and libzmq frees room in a reply
            // queue only in steps of half the high-water mark of 32 (server_test lost replies
            // with 32 outstanding).
            while (drain(i - answered >= 16 ? 5000ms : 0ms)) {
            }
        }
        while (answered < total && drain(5000ms)) {
        }
        CHECK(answered == total);
        auto pong = d.client(a).ping();
        REQUIRE(pong.ok());
        CHECK(pong->peer == "clinic-a");
    }

    // The audit log verifies and says what crossed the boundary.
    REQUIRE(run("coordinator", {"audit", "verify", "--store", d.store().string()}).exit_code == 0);
    auto report_run =
        run("coordinator", {"audit", "report", "--store", d.store().string(), "--json"});
    REQUIRE(report_run.exit_code == 0);
    auto report = json::parse(report_run.out);
    REQUIRE(report.ok());
    const auto& report_sites = report->find("sites")->as_object();
    CHECK(report_sites.at("clinic-a").find("accepted")->as_array().size() == 1);
    CHECK(report_sites.at("clinic-a").find("refused")->as_array().size() >= 6);
    CHECK(report_sites.at("clinic-b").find("refused")->as_array().size() == 1);
    const auto& clients = report->find("clients")->as_object();
    CHECK(clients.at("viewer").find("transfers_accepted")->as_int() == 2 - 1);
    CHECK(clients.at("viewer").find("motions_sent")->as_int() == 1);
    CHECK(clients.at("viewer").find("transfers_refused")->as_array().size() == 1);

    // SIGTERM: a clean stop, the endpoint file removed.
    d.process().signal(SIGTERM);
    auto exit_code = d.process().wait(20s);
    REQUIRE(exit_code.has_value());
    CHECK(*exit_code == 0);
    CHECK_FALSE(std::filesystem::exists(coord::StorePaths{d.store()}.serve_endpoint()));
    // The refused handshakes (a stranger's, a revoked site's) are one summary, written at the
    // latest at shutdown.
    auto final_run =
        run("coordinator", {"audit", "report", "--store", d.store().string(), "--json"});
    REQUIRE(final_run.exit_code == 0);
    auto final_report = json::parse(final_run.out);
    REQUIRE(final_report.ok());
    const auto& refused_connections = final_report->find("refused_connections")->as_array();
    REQUIRE(refused_connections.size() == 1);
    CHECK(refused_connections[0].find("refused")->as_int() >= 2);
    // So are the malformed messages: those over the frame limit have a record each, the others
    // are counted in clinic-a's "requests" summary.
    CHECK(final_report->find("malformed")->find("clinic-a")->as_int() >= 600);
}

TEST_CASE("federation: kill -9 of the coordinator during an upload loses nothing",
          "[coordinator][federation][integration][fault]") {
    Deployment d;
    auto a = d.add("clinic-a", "site");
    d.serve();
    // An earlier model, published normally.
    test::write_walk_model(d.dir() / "model-v1", "stomp", 1);
    REQUIRE(d.publish(d.dir() / "model-v1", a).exit_code == 0);
    auto earlier = d.models();
    REQUIRE(earlier.size() == 1);
    std::string endpoint = d.endpoint();

    // A bigger model uploaded in small chunks; the coordinator is killed a third of the way.
    test::write_walk_model(d.dir() / "model-v2", "stomp", 2, "small");
    Bundle next = crafted(d.dir() / "model-v2", a, "clinic-a");
    std::atomic<bool> killed{false};
    std::thread upload_thread;
    Result<net::UploadResult> result = Status::internal("not run");
    auto progress = [&](uint64_t received, uint64_t total) {
        if (!killed && received > total / 3) {
            killed = true;
            d.process().signal(SIGKILL);
        }
    };
    upload_thread = std::thread([&] { result = upload(d, a, next, 64 << 10, progress); });
    // Wait for the kill, check the registry while the coordinator is down, restart it.
    auto deadline = std::chrono::steady_clock::now() + 60s;
    while (!killed && std::chrono::steady_clock::now() < deadline)
        std::this_thread::sleep_for(10ms);
    REQUIRE(killed);
    REQUIRE(d.process().wait(10s) == 128 + SIGKILL);
    auto during = d.models();
    REQUIRE(during.size() == 1);  // no partial bundle visible
    CHECK(during[0].weights_sha256 == earlier[0].weights_sha256);
    CHECK_FALSE(
        std::filesystem::is_empty(coord::StorePaths{d.store()}.uploads()));  // staged bytes kept
    // The crash also left a torn audit record (a power cut mid-append): serve must repair it.
    {
        std::ofstream log(coord::StorePaths{d.store()}.audit_log(), std::ios::app);
        log << R"({"decision":"accepted","detail":{"upload")";
    }
    d.serve(endpoint);  // same port: the site reconnects by itself
    upload_thread.join();
    INFO(d.process().err());
    INFO(result.status().message());
    REQUIRE(result.ok());
    CHECK(result->receipt.version == 2);

    auto after = d.models();
    REQUIRE(after.size() == 2);
    CHECK(after[0].weights_sha256 == earlier[0].weights_sha256);
    CHECK(after[1].weights_sha256 == util::sha256_hex(next.weights));
    auto stored = util::sha256_file_hex(coord::StorePaths{d.store()}.models() / "stomp" / "1" /
                                        "weights.safetensors");
    REQUIRE(stored.ok());
    CHECK(*stored == earlier[0].weights_sha256);
    CHECK(std::filesystem::is_empty(coord::StorePaths{d.store()}.uploads()));

    // The chain verifies, with the repair recorded, and the upload resumed: the bytes the
    // coordinator accepted for it add up to the bundle plus at most the chunks in flight.
    auto records = d.records();
    int repairs = 0;
    std::string upload_id;
    for (const auto& r : records) {
        if (r.entry.kind == "audit-repair") ++repairs;
        if (r.entry.kind == "publish-commit" && r.entry.decision == "accepted" &&
            r.entry.detail.at("version").as_int() == 2) {
            upload_id = r.entry.detail.at("upload").as_string();
        }
    }
    CHECK(repairs == 1);
    REQUIRE_FALSE(upload_id.empty());
    uint64_t accepted_bytes = 0;
    for (const auto& r : records) {
        if (r.entry.kind == "publish-chunk" && r.entry.decision == "accepted" &&
            r.entry.detail.at("upload").as_string() == upload_id) {
            accepted_bytes += static_cast<uint64_t>(r.entry.detail.at("bytes").as_int());
        }
    }
    const uint64_t stream_bytes =
        next.manifest.size() + next.signature.size() + next.weights.size();
    CHECK(accepted_bytes >= stream_bytes);
    CHECK(accepted_bytes <= stream_bytes + 2 * (64 << 10));
    d.process().signal(SIGTERM);
    CHECK(d.process().wait(20s) == 0);
}

TEST_CASE("federation: coordinator transfer --connect writes what --store writes, byte for byte",
          "[coordinator][federation][integration][transfer]") {
    Deployment d;
    auto a = d.add("clinic-a", "site");
    auto b = d.add("clinic-b", "site");
    auto viewer = d.add("viewer", "client");
    d.serve();
    // stomp has two versions (the latest is used unless pinned), glide one.
    test::write_walk_model(d.dir() / "stomp-1", "stomp", 1);
    test::write_walk_model(d.dir() / "stomp-2", "stomp", 2);
    test::write_walk_model(d.dir() / "glide-1", "glide", 3);
    for (const auto& [model, keys] :
         {std::make_pair(d.dir() / "stomp-1", a), std::make_pair(d.dir() / "stomp-2", a),
          std::make_pair(d.dir() / "glide-1", b)}) {
        auto published = d.publish(model, keys);
        INFO(published.err);
        REQUIRE(published.exit_code == 0);
    }
    const auto motion_path = d.dir() / "walk.bvh";
    REQUIRE(util::write_file_atomic(motion_path, test::walk_bvh(90)).ok());

    const std::string pub = coord::StorePaths{d.store()}.public_key().string();
    auto transfer = [&](const std::filesystem::path& out, std::vector<std::string> where,
                        std::vector<std::string> extra = {}) {
        std::vector<std::string> args = {"transfer",
                                         "--from",
                                         "stomp",
                                         "--to",
                                         "glide",
                                         "--motion",
                                         motion_path.string(),
                                         "--out",
                                         out.string(),
                                         "--steps",
                                         "6",
                                         "--keyframes",
                                         "2.5",
                                         "--seed",
                                         "3",
                                         "--json"};
        args.insert(args.end(), where.begin(), where.end());
        args.insert(args.end(), extra.begin(), extra.end());
        return run("coordinator", args);
    };
    const std::vector<std::string> remote = {
        "--connect",         d.endpoint(), "--key", (viewer / "site.key").string(),
        "--coordinator-key", pub};
    const std::vector<std::string> local = {"--store", d.store().string()};
    auto read = [](const std::filesystem::path& p) {
        auto text = util::read_file(p, 1 << 26);
        REQUIRE(text.ok());
        return *text;
    };

    // Latest versions, KMCG: the remote result is the local one's bytes.
    auto remote_run = transfer(d.dir() / "remote.bvh", remote);
    INFO(remote_run.err);
    REQUIRE(remote_run.exit_code == 0);
    auto summary = json::parse(remote_run.out);
    REQUIRE(summary.ok());
    CHECK(summary->find("from")->find("version")->as_int() == 2);
    CHECK(summary->find("to")->find("version")->as_int() == 1);
    CHECK(summary->find("frames_out")->as_int() == 90);
    CHECK(summary->find("coordinator")->as_string() == d.endpoint());
    const int64_t audit_seq = summary->find("audit_seq")->as_int();
    bool recorded = false;
    for (const auto& r : d.records()) {
        recorded |= r.seq == audit_seq && r.entry.kind == "transfer" && r.entry.peer == "viewer" &&
                    r.entry.decision == "accepted";
    }
    CHECK(recorded);
    auto local_run = transfer(d.dir() / "local.bvh", local);
    INFO(local_run.err);
    REQUIRE(local_run.exit_code == 0);
    const std::string remote_bvh = read(d.dir() / "remote.bvh");
    CHECK(remote_bvh == read(d.dir() / "local.bvh"));

    // A pinned older version and another method travel too, and are honoured.
    const std::vector<std::string> pinned = {"--from-version", "1", "--method", "vanilla"};
    auto remote_pinned = transfer(d.dir() / "remote-v1.bvh", remote, pinned);
    INFO(remote_pinned.err);
    REQUIRE(remote_pinned.exit_code == 0);
    CHECK(json::parse(remote_pinned.out)->find("from")->find("version")->as_int() == 1);
    REQUIRE(transfer(d.dir() / "local-v1.bvh", local, pinned).exit_code == 0);
    const std::string pinned_bvh = read(d.dir() / "remote-v1.bvh");
    CHECK(pinned_bvh == read(d.dir() / "local-v1.bvh"));
    CHECK(pinned_bvh != remote_bvh);

    // Refusals name the cause; an existing output stays as it was.
    const auto out = d.dir() / "remote.bvh";
    auto missing_version = transfer(out, remote, {"--from-version", "9"});
    CHECK(missing_version.exit_code == 1);
    CHECK_THAT(missing_version.err, Catch::Contains("no version 9 of style 'stomp'"));
    auto as_site = transfer(out, {"--connect", d.endpoint(), "--key", (a / "site.key").string(),
                                  "--coordinator-key", pub});
    CHECK(as_site.exit_code == 1);
    CHECK_THAT(as_site.err, Catch::Contains("--role client"));
    const auto garbage = d.dir() / "garbage.bvh";
    REQUIRE(util::write_file_atomic(garbage, "HIERARCHY\nROOT Hips\n{\n").ok());
    // The records of requests, not the interval's counts of pings and listings ("requests"
    // records), which a slow run may reach the end of at any moment.
    auto request_records = [&d] {
        size_t count = 0;
        for (const audit::Record& r : d.records()) count += r.entry.kind != "requests";
        return count;
    };
    const size_t records_before = request_records();
    auto bad_motion =
        run("coordinator", {"transfer", "--from", "stomp", "--to", "glide", "--motion",
                            garbage.string(), "--out", out.string(), "--connect", d.endpoint(),
                            "--key", (viewer / "site.key").string(), "--coordinator-key", pub});
    CHECK(bad_motion.exit_code == 1);
    CHECK_THAT(bad_motion.err, Catch::Contains("garbage.bvh"));
    CHECK(request_records() == records_before);  // refused before anything was sent
    CHECK(read(out) == remote_bvh);

    // Usage errors (exit 2): one of --store / --connect, and what --connect needs.
    auto both = transfer(out, local, remote);
    CHECK(both.exit_code == 2);
    CHECK_THAT(both.err, Catch::Contains("--store and --connect exclude each other"));
    auto neither = transfer(out, {});
    CHECK(neither.exit_code == 2);
    CHECK_THAT(neither.err, Catch::Contains("give --store DIR"));
    auto no_key = transfer(out, {"--connect", d.endpoint(), "--coordinator-key", pub});
    CHECK(no_key.exit_code == 2);
    CHECK_THAT(no_key.err, Catch::Contains("--connect needs --key FILE"));
    auto threads = transfer(out, remote, {"--threads", "2"});
    CHECK(threads.exit_code == 2);
    CHECK_THAT(threads.err, Catch::Contains("serve --torch-threads"));
    CHECK(read(out) == remote_bvh);

    // Every option of a local transfer travels: the remote bytes equal the local ones.
    const std::vector<std::string> tuned = {"--blend",     "3",   "--keyframe-restyle", "0",
                                            "--content",   "0.8", "--renoise",          "400",
                                            "--invert-to", "999", "--path-guidance",    "1.5"};
    auto remote_tuned = transfer(d.dir() / "remote-tuned.bvh", remote, tuned);
    INFO(remote_tuned.err);
    REQUIRE(remote_tuned.exit_code == 0);
    REQUIRE(transfer(d.dir() / "local-tuned.bvh", local, tuned).exit_code == 0);
    const std::string tuned_bvh = read(d.dir() / "remote-tuned.bvh");
    CHECK(tuned_bvh == read(d.dir() / "local-tuned.bvh"));
    CHECK(tuned_bvh != remote_bvh);
    // and the coordinator bounds them like a local transfer does
    auto out_of_bounds = transfer(out, remote, {"--renoise", "1000"});
    CHECK(out_of_bounds.exit_code == 2);
    CHECK(read(out) == remote_bvh);

    d.process().signal(SIGTERM);
    CHECK(d.process().wait(20s) == 0);
}

TEST_CASE(
    "federation: the receipts and heads peers keep verify with audit verify --expect, "
    "edited or foreign ones are refused",
    "[coordinator][federation][integration][receipt]") {
    Deployment d;
    auto a = d.add("clinic-a", "site");
    auto viewer = d.add("viewer", "client");
    d.serve();
    auto read = [](const std::filesystem::path& p) {
        auto text = util::read_file(p, 1 << 26);
        REQUIRE(text.ok());
        return *text;
    };
    auto write = [](const std::filesystem::path& p, const std::string& text) {
        REQUIRE(util::write_file_atomic(p, text).ok());
    };
    const std::string store = d.store().string();
    const std::string pub = coord::StorePaths{d.store()}.public_key().string();

    // The site keeps what `site_trainer publish --json` prints.
    test::write_walk_model(d.dir() / "stomp-1", "stomp", 21);
    auto published = d.publish(d.dir() / "stomp-1", a);
    INFO(published.err);
    REQUIRE(published.exit_code == 0);
    const auto publish_receipt = d.dir() / "publish-receipt.json";
    write(publish_receipt, published.out);
    auto publication = json::parse(published.out);
    REQUIRE(publication.ok());
    auto kept = net::publish_receipt_from_json(*publication);
    REQUIRE(kept.ok());
    // It names the key the site checked it with, as a transfer receipt does.
    CHECK(kept->coordinator_key == net::signing_key_hex(d.coordinator_key().signing_key));

    // The client keeps its transfer's receipt; it is of the bytes written.
    const auto motion_path = d.dir() / "walk.bvh";
    write(motion_path, test::walk_bvh(60));
    auto transfer = [&](const std::string& coordinator_key, const std::filesystem::path& out,
                        const std::filesystem::path& receipt) {
        return run("coordinator", {"transfer",
                                   "--connect",
                                   d.endpoint(),
                                   "--key",
                                   (viewer / "site.key").string(),
                                   "--coordinator-key",
                                   coordinator_key,
                                   "--from",
                                   "stomp",
                                   "--to",
                                   "stomp",
                                   "--motion",
                                   motion_path.string(),
                                   "--out",
                                   out.string(),
                                   "--receipt",
                                   receipt.string(),
                                   "--method",
                                   "vanilla",
                                   "--steps",
                                   "2"});
    };
    const auto transfer_receipt = d.dir() / "transfer-receipt.json";
    auto transferred = transfer(pub, d.dir() / "out.bvh", transfer_receipt);
    INFO(transferred.err);
    REQUIRE(transferred.exit_code == 0);
    auto receipt_json = json::parse(read(transfer_receipt));
    REQUIRE(receipt_json.ok());
    auto receipt = net::transfer_receipt_from_json(*receipt_json);
    REQUIRE(receipt.ok());
    CHECK(receipt->client == "viewer");
    CHECK(receipt->output_sha256 == util::sha256_hex(read(d.dir() / "out.bvh")));
    CHECK(receipt->motion_sha256 == util::sha256_hex(read(motion_path)));

    // Any peer keeps the signed head.
    const auto head = d.dir() / "head.json";
    auto headed = run("coordinator", {"audit", "head", "--connect", d.endpoint(), "--key",
                                      (a / "site.key").string(), "--coordinator-key", pub, "--out",
                                      head.string()});
    INFO(headed.err);
    REQUIRE(headed.exit_code == 0);

    auto verify = [&](const std::filesystem::path& file) {
        return run("coordinator", {"audit", "verify", "--store", store, "--expect", file.string()});
    };
    for (const auto& file : {publish_receipt, transfer_receipt, head}) {
        auto verified = verify(file);
        INFO(file.string() << ": " << verified.err);
        CHECK(verified.exit_code == 0);
        CHECK_THAT(verified.out, Catch::Contains("matches"));
    }

    // Edited after signing: one digit of the output digest, the version of the publication.
    auto edited = *receipt_json;
    std::string digest = edited["output_sha256"].as_string();
    digest[0] = digest[0] == '0' ? '1' : '0';
    edited["output_sha256"] = digest;
    write(d.dir() / "edited.json", json::dump(edited));
    auto refused = verify(d.dir() / "edited.json");
    CHECK(refused.exit_code == 1);
    CHECK_THAT(refused.err, Catch::Contains("edited or forged"));
    (*publication)["version"] = 2;
    write(d.dir() / "edited-publish.json", json::dump(*publication));
    refused = verify(d.dir() / "edited-publish.json");
    CHECK(refused.exit_code == 1);
    CHECK_THAT(refused.err, Catch::Contains("edited or forged"));
    // Kept before receipts named their key: it still verifies, and an edit still fails.
    auto unnamed = *kept;
    unnamed.coordinator_key.clear();
    write(d.dir() / "unnamed-publish.json", json::dump(net::publish_receipt_to_json(unnamed)));
    auto verified_unnamed = verify(d.dir() / "unnamed-publish.json");
    INFO(verified_unnamed.err);
    CHECK(verified_unnamed.exit_code == 0);

    // From another coordinator: the same facts signed with another store's key.
    const auto other_store = d.dir() / "other-store";
    REQUIRE(run("coordinator", {"init", "--store", other_store.string()}).exit_code == 0);
    auto other = net::read_secret_identity(coord::StorePaths{other_store}.secret_key());
    REQUIRE(other.ok());
    net::TransferReceipt foreign = *receipt;
    foreign.coordinator_key = net::signing_key_hex(other->public_identity.signing_key);
    REQUIRE(net::sign_transfer_receipt(foreign, other->signing_secret).ok());
    write(d.dir() / "foreign.json", json::dump(net::transfer_receipt_to_json(foreign)));
    refused = verify(d.dir() / "foreign.json");
    CHECK(refused.exit_code == 1);
    CHECK_THAT(refused.err, Catch::Contains("signed by another coordinator"));
    auto head_json = json::parse(read(head));
    REQUIRE(head_json.ok());
    auto foreign_head = net::audit_head_from_json(*head_json);
    REQUIRE(foreign_head.ok());
    foreign_head->coordinator_key = foreign.coordinator_key;
    REQUIRE(net::sign_audit_head(*foreign_head, other->signing_secret).ok());
    write(d.dir() / "foreign-head.json", json::dump(net::audit_head_to_json(*foreign_head)));
    refused = verify(d.dir() / "foreign-head.json");
    CHECK(refused.exit_code == 1);
    CHECK_THAT(refused.err, Catch::Contains("signed by another coordinator"));
    net::ReceiptReply foreign_publication = *kept;
    foreign_publication.coordinator_key = foreign.coordinator_key;
    auto foreign_signature =
        bundle::ed25519_sign(other->signing_secret, net::receipt_signed_bytes(foreign_publication));
    REQUIRE(foreign_signature.ok());
    foreign_publication.signature = util::to_hex(*foreign_signature);
    write(d.dir() / "foreign-publish.json",
          json::dump(net::publish_receipt_to_json(foreign_publication)));
    refused = verify(d.dir() / "foreign-publish.json");
    CHECK(refused.exit_code == 1);
    CHECK_THAT(refused.err, Catch::Contains("signed by another coordinator"));

    // A head the log no longer reaches: the log was cut back before the head's record.
    const auto copy = d.dir() / "copy";
    std::filesystem::create_directories(copy);
    std::filesystem::copy(d.store(), copy / "store", std::filesystem::copy_options::recursive);
    const auto copied_log = coord::StorePaths{copy / "store"}.audit_log();
    // Keep the records before the head's (later ones, such as an interval's "requests" counts,
    // may follow it in the log).
    auto signed_head = net::audit_head_from_json(*head_json);
    REQUIRE(signed_head.ok());
    size_t kept_records = 0;
    for (const audit::Record& r : d.records()) {
        if (r.seq == signed_head->seq) break;
        ++kept_records;
    }
    std::string log_text = read(copied_log);
    size_t cut_at = 0;
    for (size_t i = 0; i < kept_records; ++i) cut_at = log_text.find('\n', cut_at) + 1;
    REQUIRE(cut_at > 0);
    log_text.resize(cut_at);
    write(copied_log, log_text);
    auto cut = run("coordinator", {"audit", "verify", "--store", (copy / "store").string(),
                                   "--expect", head.string()});
    CHECK(cut.exit_code == 1);
    CHECK_THAT(cut.err, Catch::Contains("truncated or rewritten"));

    // The client checks the receipt before it writes: a pinned key file with the coordinator's
    // CURVE key but another signing key gets the transfer, refuses its receipt, writes nothing.
    net::PublicIdentity mixed = d.coordinator_key();
    mixed.signing_key = other->public_identity.signing_key;
    write(d.dir() / "mixed.pub", net::public_identity_to_json(mixed));
    auto unchecked =
        transfer((d.dir() / "mixed.pub").string(), d.dir() / "never.bvh", d.dir() / "never.json");
    CHECK(unchecked.exit_code == 1);
    CHECK_THAT(unchecked.err, Catch::Contains("receipt"));
    CHECK_FALSE(std::filesystem::exists(d.dir() / "never.bvh"));
    CHECK_FALSE(std::filesystem::exists(d.dir() / "never.json"));

    d.process().signal(SIGTERM);
    CHECK(d.process().wait(20s) == 0);
}
