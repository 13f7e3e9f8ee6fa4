// Transfer workers on 127.0.0.1: `coordinator serve` and `coordinator worker` as their
// own processes with real keys. Transfers spread over two workers (the audit says which ran each),
// `kill -9` of a worker mid-transfer still returns the local transfer's bytes, unregistered and
// revoked worker keys never get a job, and a model whose digest does not match is refused.
#include <signal.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <future>
#include <optional>
#include <stdexcept>
#include <thread>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/motion/motion_size.h"
#include "common/net/identity.h"
#include "common/net/mdp.h"
#include "common/net/statements.h"
#include "common/net/transport.h"
#include "common/util/clock.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/server/transfer_cost.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/expectation.h"
#include "coordinator/store/model_store.h"
#include "coordinator/store/store.h"
#include "coordinator/worker/worker.h"
#include "tests/coordinator/federation/process.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/signed_bundles.h"
#include "tests/coordinator/federation/walk_models.h"
#include "tests/test_support.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

constexpr const char* kHeartbeatMs = "200";

test::ProcessResult run(const std::string& program, std::vector<std::string> args) {
    args.insert(args.begin(), test::executable(program).string());
    return test::run_process(args);
}

std::string read_text(const std::filesystem::path& path) {
    auto text = util::read_file(path, 1 << 26);
    REQUIRE(text.ok());
    return *text;
}

std::string record_detail(const audit::Record& r, const char* key) {
    auto it = r.entry.detail.find(key);
    if (it == r.entry.detail.end()) return "";
    if (it->second.is_string()) return it->second.as_string();
    if (it->second.is_int()) return std::to_string(it->second.as_int());
    if (it->second.is_bool()) return it->second.as_bool() ? "true" : "false";
    return "";
}

// A store, its peers' keys, `coordinator serve` and its workers, in a scratch directory.
class Federation {
public:
    Federation() : store_(dir_ / "store") {
        REQUIRE(run("coordinator", {"init", "--store", store_.string()}).exit_code == 0);
    }
    ~Federation() {
        workers_.clear();
        serve_.reset();
    }

    std::filesystem::path keys(const std::string& name) {
        auto dir = dir_ / ("keys-" + name);
        if (!std::filesystem::exists(dir)) {
            REQUIRE(run("site_trainer", {"keygen", "--out", dir.string()}).exit_code == 0);
        }
        return dir;
    }

    std::filesystem::path add(const std::string& name, const std::string& role) {
        auto dir = keys(name);
        auto added = run("coordinator", {"sites", "add", "--store", store_.string(), "--name", name,
                                         "--pub", (dir / "site.pub").string(), "--role", role});
        INFO(added.err);
        REQUIRE(added.exit_code == 0);
        return dir;
    }

    // The cast of most tests here: sites clinic-a and clinic-b, the client viewer and `workers`
    // (keys of role worker, not started), served as serve() does, with clinic-a's stomp and
    // clinic-b's glide published.
    void serve_stomp_and_glide(const std::vector<std::string>& workers,
                               const std::string& recheck_share = "0") {
        add("clinic-a", "site");
        add("clinic-b", "site");
        add("viewer", "client");
        for (const std::string& worker : workers) add(worker, "worker");
        serve(recheck_share);
        publish("stomp", "clinic-a", 1);
        publish("glide", "clinic-b", 2);
    }

    // Serves with one transfer thread. The re-run check is off (a random share of results would
    // run on the coordinator, and these tests count where each ran) unless `recheck_share` says.
    void serve(const std::string& recheck_share = "0") {
        serve_ = std::make_unique<test::BackgroundProcess>(
            std::vector<std::string>{test::executable("coordinator").string(), "serve", "--store",
                                     store_.string(), "--bind", "tcp://127.0.0.1:0", "--workers",
                                     "1", "--heartbeat-ms", kHeartbeatMs, "--worker-recheck-share",
                                     recheck_share},
            dir_.path());
        auto endpoint = test::wait_for_line(coord::StorePaths{store_}.serve_endpoint(), 60s);
        INFO(serve_->err());
        REQUIRE(endpoint.has_value());
        endpoint_ = *endpoint;
    }

    // Starts `coordinator worker` with the key of `name` (registered or not). With `pause_claim`:
    // sb_test_pausing_worker instead, which stops itself on accepting a job while that file
    // exists (and claims the file, so only one worker does).
    test::BackgroundProcess& start_worker(const std::string& name,
                                          const std::filesystem::path& pause_claim = {}) {
        std::vector<std::string> args = {test::executable("coordinator").string(), "worker"};
        if (!pause_claim.empty()) {
            args = {test::executable("sb_test_pausing_worker").string(), pause_claim.string(),
                    "worker"};
        }
        for (const std::string& a :
             {std::string("--connect"), endpoint_, std::string("--key"),
              (keys(name) / "site.key").string(), std::string("--coordinator-key"), pub(),
              std::string("--cache"), cache(name).string(), std::string("--heartbeat-ms"),
              std::string(kHeartbeatMs)}) {
            args.push_back(a);
        }
        workers_[name] = std::make_unique<test::BackgroundProcess>(args, dir_.path());
        return *workers_[name];
    }
    test::BackgroundProcess& worker(const std::string& name) { return *workers_.at(name); }
    std::filesystem::path cache(const std::string& name) const { return dir_ / ("cache-" + name); }

    void publish(const std::string& style, const std::string& site, uint64_t seed) {
        auto model = dir_ / ("model-" + style);
        test::write_walk_model(model, style, seed);
        auto published = run("site_trainer", {"publish", "--model", model.string(), "--key",
                                              (keys(site) / "site.key").string(), "--coordinator",
                                              endpoint_, "--coordinator-key", pub()});
        INFO(published.err);
        REQUIRE(published.exit_code == 0);
    }

    std::vector<std::string> transfer_args(const std::filesystem::path& motion,
                                           const std::filesystem::path& out, int steps) const {
        return {"transfer",
                "--from",
                "stomp",
                "--to",
                "glide",
                "--motion",
                motion.string(),
                "--out",
                out.string(),
                "--steps",
                std::to_string(steps),
                "--seed",
                "5"};
    }
    test::ProcessResult remote_transfer(const std::string& client,
                                        const std::filesystem::path& motion,
                                        const std::filesystem::path& out, int steps) {
        auto args = transfer_args(motion, out, steps);
        for (const std::string& a :
             {std::string("--connect"), endpoint_, std::string("--key"),
              (keys(client) / "site.key").string(), std::string("--coordinator-key"), pub()}) {
            args.push_back(a);
        }
        return run("coordinator", args);
    }
    test::ProcessResult local_transfer(const std::filesystem::path& motion,
                                       const std::filesystem::path& out, int steps) {
        auto args = transfer_args(motion, out, steps);
        args.push_back("--store");
        args.push_back(store_.string());
        return run("coordinator", args);
    }

    std::vector<audit::Record> records() const {
        auto report = audit::verify_log(coord::StorePaths{store_}.audit_log(), true);
        REQUIRE(report.ok());
        REQUIRE(report->ok);
        return report->parsed;
    }
    // Waits (up to a minute) until a record satisfies `match`.
    std::optional<audit::Record> wait_for_record(
        const std::function<bool(const audit::Record&)>& match) const {
        for (int i = 0; i < 3000; ++i) {
            for (const audit::Record& r : records()) {
                if (match(r)) return r;
            }
            std::this_thread::sleep_for(20ms);
        }
        return std::nullopt;
    }
    void wait_ready(const std::string& worker) const {
        auto ready = wait_for_record([&](const audit::Record& r) {
            return r.entry.kind == "worker-ready" && r.entry.peer == worker &&
                   r.entry.decision == "accepted";
        });
        INFO("worker " << worker << " never said READY");
        REQUIRE(ready.has_value());
    }
    json::Value report() const {
        auto result = run("coordinator", {"audit", "report", "--store", store_.string(), "--json"});
        INFO(result.err);
        REQUIRE(result.exit_code == 0);
        auto parsed = json::parse(result.out);
        REQUIRE(parsed.ok());
        return *parsed;
    }

    const test::TempDir& dir() const { return dir_; }
    const std::string& endpoint() const { return endpoint_; }
    const std::filesystem::path& store() const { return store_; }
    std::string pub() const { return coord::StorePaths{store_}.public_key().string(); }

private:
    test::TempDir dir_{"sbworkers"};
    std::filesystem::path store_;
    std::unique_ptr<test::BackgroundProcess> serve_;
    std::map<std::string, std::unique_ptr<test::BackgroundProcess>> workers_;
    std::string endpoint_;
};

// Where each transfer of the audit report ran, by the request's record.
std::map<std::string, std::string> ran_on(const json::Value& report) {
    std::map<std::string, std::string> out;
    for (const json::Value& t : report.find("transfers")->as_array()) {
        out[t.find("request_seq")->as_string()] = t.find("ran_on")->as_string();
    }
    return out;
}

}  // namespace

TEST_CASE(
    "workers: transfers spread over two workers and kill -9 of one mid-transfer returns "
    "the local bytes",
    "[coordinator][workers][integration]") {
    Federation f;
    f.serve_stomp_and_glide({"w1", "w2"});
    const auto motion = f.dir() / "walk.bvh";
    REQUIRE(util::write_file_atomic(motion, test::walk_bvh(90)).ok());
    REQUIRE(f.local_transfer(motion, f.dir() / "local.bvh", 4).exit_code == 0);
    const std::string local = read_text(f.dir() / "local.bvh");

    // No worker yet: the coordinator's own thread runs it.
    auto own = f.remote_transfer("viewer", motion, f.dir() / "own.bvh", 4);
    INFO(own.err);
    REQUIRE(own.exit_code == 0);
    CHECK(read_text(f.dir() / "own.bvh") == local);

    // The worker that accepts a job while `claim` exists stops itself before working on it.
    const auto claim = f.dir() / "pause-claim";
    f.start_worker("w1", claim);
    f.start_worker("w2", claim);
    f.wait_ready("w1");
    f.wait_ready("w2");
    for (int i = 0; i < 4; ++i) {
        const auto out = f.dir() / ("remote-" + std::to_string(i) + ".bvh");
        auto remote = f.remote_transfer("viewer", motion, out, 4);
        INFO(remote.err);
        REQUIRE(remote.exit_code == 0);
        CHECK(read_text(out) == local);
    }
    std::map<std::string, int> by_place;
    for (const auto& [request, place] : ran_on(f.report())) ++by_place[place];
    CHECK(by_place["coordinator"] == 1);
    CHECK(by_place["worker w1"] >= 1);
    CHECK(by_place["worker w2"] >= 1);
    CHECK(by_place["worker w1"] + by_place["worker w2"] == 4);
    // Both fetched the models (two styles each, verified and cached).
    for (const char* w : {"w1", "w2"}) {
        CHECK(std::filesystem::exists(f.cache(w) / "stomp" / "1" / "weights.safetensors"));
        CHECK(std::filesystem::exists(f.cache(w) / "glide" / "1" / "manifest.sig"));
    }

    // A long transfer; the worker that gets it stops itself on accepting the job and is killed
    // there, holding it (so it cannot have finished the transfer before the kill).
    const auto long_motion = f.dir() / "long.bvh";
    REQUIRE(util::write_file_atomic(long_motion, test::walk_bvh(300)).ok());
    REQUIRE(f.local_transfer(long_motion, f.dir() / "local-long.bvh", 30).exit_code == 0);
    const size_t records_before = f.records().size();
    REQUIRE(util::write_file_atomic(claim, "").ok());
    auto pending = std::async(std::launch::async, [&] {
        return f.remote_transfer("viewer", long_motion, f.dir() / "remote-long.bvh", 30);
    });
    std::string victim;
    for (auto guard = std::chrono::steady_clock::now() + 60s;
         victim.empty() && std::chrono::steady_clock::now() < guard;
         std::this_thread::sleep_for(20ms)) {
        for (const char* w : {"w1", "w2"}) {
            if (f.worker(w).stopped()) victim = w;
        }
    }
    REQUIRE(!victim.empty());
    const std::string survivor = victim == "w1" ? "w2" : "w1";
    f.worker(victim).signal(SIGKILL);
    auto handed = f.wait_for_record([&](const audit::Record& r) {
        return static_cast<size_t>(r.seq) > records_before && r.entry.kind == "worker-request" &&
               r.entry.peer == victim;
    });
    REQUIRE(handed.has_value());
    auto remote = pending.get();
    INFO(remote.err);
    REQUIRE(remote.exit_code == 0);
    CHECK(read_text(f.dir() / "remote-long.bvh") == read_text(f.dir() / "local-long.bvh"));

    const std::string request_seq = record_detail(*handed, "request_seq");
    bool requeued = false;
    for (const audit::Record& r : f.records()) {
        requeued |= r.entry.kind == "worker-lost" && r.entry.peer == victim &&
                    record_detail(r, "request_seq") == request_seq &&
                    record_detail(r, "requeued") == "true";
    }
    CHECK(requeued);
    CHECK(ran_on(f.report())[request_seq] == "worker " + survivor);
}

TEST_CASE(
    "workers: serve --worker-recheck-share 1 re-runs every worker result, and audit report "
    "counts the checks",
    "[coordinator][workers][integrity]") {
    Federation f;
    f.serve_stomp_and_glide({"w1"}, "1");
    const auto motion = f.dir() / "walk.bvh";
    REQUIRE(util::write_file_atomic(motion, test::walk_bvh(90)).ok());
    REQUIRE(f.local_transfer(motion, f.dir() / "local.bvh", 4).exit_code == 0);
    f.start_worker("w1");
    f.wait_ready("w1");
    for (int i = 0; i < 2; ++i) {
        const auto out = f.dir() / ("remote-" + std::to_string(i) + ".bvh");
        auto remote = f.remote_transfer("viewer", motion, out, 4);
        INFO(remote.err);
        REQUIRE(remote.exit_code == 0);
        CHECK(read_text(out) == read_text(f.dir() / "local.bvh"));
    }
    // Both results were the worker's (it ran them) and both were checked against a re-run.
    const json::Value report = f.report();
    const json::Value* w1 = report.find("workers")->find("w1");
    REQUIRE(w1 != nullptr);
    CHECK(w1->find("replies")->as_int() == 2);
    CHECK(w1->find("checks_passed")->as_int() == 2);
    CHECK(w1->find("checks_failed")->as_int() == 0);
    for (const auto& [request, place] : ran_on(report)) CHECK(place == "worker w1");
    auto text = run("coordinator", {"audit", "report", "--store", f.store().string()});
    REQUIRE(text.exit_code == 0);
    CHECK_THAT(text.out, Catch::Contains("re-run checks 2 passed, 0 failed"));
}

TEST_CASE("workers: a worker whose job's client disconnects abandons the job and is free again",
          "[coordinator][workers][integration]") {
    Federation f;
    f.serve_stomp_and_glide({"w1"});
    f.start_worker("w1");
    f.wait_ready("w1");
    const auto motion = f.dir() / "long.bvh";
    REQUIRE(util::write_file_atomic(motion, test::walk_bvh(300)).ok());

    // A transfer of 1000 steps (minutes of work); its client is killed once w1 has the job.
    const size_t records_before = f.records().size();
    auto args = f.transfer_args(motion, f.dir() / "never.bvh", 1000);
    args.insert(args.begin(), test::executable("coordinator").string());
    for (const std::string& a :
         {std::string("--connect"), f.endpoint(), std::string("--key"),
          (f.keys("viewer") / "site.key").string(), std::string("--coordinator-key"), f.pub()}) {
        args.push_back(a);
    }
    auto client = std::make_unique<test::BackgroundProcess>(args, f.dir().path());
    auto handed = f.wait_for_record([&](const audit::Record& r) {
        return static_cast<size_t>(r.seq) > records_before && r.entry.kind == "worker-request";
    });
    REQUIRE(handed.has_value());
    const int64_t handed_seq = handed->seq;
    const std::string request_seq = record_detail(*handed, "request_seq");
    client->signal(SIGKILL);
    client.reset();

    // The coordinator answers it cancelled and tells w1 to stop; w1 abandons the job (it never
    // replies to it) and says READY again.
    auto ready_again = f.wait_for_record([&](const audit::Record& r) {
        return r.seq > handed_seq && r.entry.kind == "worker-ready" && r.entry.peer == "w1";
    });
    REQUIRE(ready_again.has_value());
    bool cancelled = false;
    bool told_to_stop = false;
    bool replied = false;
    for (const audit::Record& r : f.records()) {
        if (r.seq <= handed_seq) continue;
        cancelled |= r.entry.kind == "transfer-reply" && r.entry.decision == "failed" &&
                     record_detail(r, "error") == "cancelled" &&
                     record_detail(r, "request_seq") == request_seq;
        told_to_stop |= r.entry.kind == "worker-lost" && r.entry.peer == "w1" &&
                        r.entry.reason.find("client disconnected") != std::string::npos;
        replied |= r.entry.kind == "worker-reply" && record_detail(r, "request_seq") == request_seq;
    }
    CHECK(cancelled);
    CHECK(told_to_stop);
    CHECK_FALSE(replied);

    // And the next transfer runs on it.
    auto next = f.remote_transfer("viewer", motion, f.dir() / "next.bvh", 2);
    INFO(next.err);
    REQUIRE(next.exit_code == 0);
    bool handed_again = false;
    for (const audit::Record& r : f.records()) {
        handed_again |=
            r.seq > ready_again->seq && r.entry.kind == "worker-request" && r.entry.peer == "w1";
    }
    CHECK(handed_again);
}

TEST_CASE("workers: unregistered and revoked worker keys never receive a job",
          "[coordinator][workers][integration]") {
    Federation f;
    f.add("clinic-a", "site");
    f.add("clinic-b", "site");
    f.add("viewer", "client");
    f.add("good", "worker");
    f.add("fired", "worker");
    f.keys("stranger");         // never registered
    f.add("lurker", "client");  // registered, but not as a worker
    f.serve();
    f.publish("stomp", "clinic-a", 1);
    f.publish("glide", "clinic-b", 2);
    f.start_worker("stranger");
    f.start_worker("lurker");
    f.start_worker("fired");
    f.wait_ready("fired");
    auto revoked =
        run("coordinator", {"sites", "revoke", "--store", f.store().string(), "--name", "fired"});
    REQUIRE(revoked.exit_code == 0);
    auto lost = f.wait_for_record([](const audit::Record& r) {
        return r.entry.kind == "worker-lost" && r.entry.peer == "fired";
    });
    REQUIRE(lost.has_value());
    f.start_worker("good");
    f.wait_ready("good");

    const auto motion = f.dir() / "walk.bvh";
    REQUIRE(util::write_file_atomic(motion, test::walk_bvh(60)).ok());
    for (int i = 0; i < 3; ++i) {
        auto remote = f.remote_transfer("viewer", motion, f.dir() / "out.bvh", 3);
        INFO(remote.err);
        REQUIRE(remote.exit_code == 0);
    }
    int jobs = 0;
    for (const audit::Record& r : f.records()) {
        if (r.entry.kind != "worker-request") continue;
        ++jobs;
        CHECK(r.entry.peer == "good");
    }
    CHECK(jobs == 3);
    for (const auto& [request, place] : ran_on(f.report())) CHECK(place == "worker good");
    // The others never got as far as a job, and never fetched a model.
    for (const char* name : {"stranger", "lurker", "fired"}) {
        INFO(name);
        CHECK_THAT(f.worker(name).err(), !Catch::Contains("worker: job"));
        CHECK_FALSE(std::filesystem::exists(f.cache(name) / "stomp"));
    }
}

TEST_CASE("workers: a worker offered a model whose digest does not match refuses it",
          "[coordinator][workers][integration]") {
    Federation f;
    f.serve_stomp_and_glide({"w1"});
    // The store's copy of glide changes after it was accepted (a disk fault, or an intruder):
    // the job still names the digest the coordinator accepted.
    const auto manifest = f.store() / "models" / "glide" / "1" / "manifest.json";
    std::string text = read_text(manifest);
    text.replace(text.find("glide"), 5, "glid3");
    REQUIRE(util::write_file_atomic(manifest, text).ok());
    f.start_worker("w1");
    f.wait_ready("w1");

    const auto motion = f.dir() / "walk.bvh";
    REQUIRE(util::write_file_atomic(motion, test::walk_bvh(60)).ok());
    auto remote = f.remote_transfer("viewer", motion, f.dir() / "out.bvh", 3);
    CHECK(remote.exit_code == 1);
    CHECK_THAT(remote.err, Catch::Contains("glide/1") && Catch::Contains("refused"));
    CHECK_FALSE(std::filesystem::exists(f.dir() / "out.bvh"));
    CHECK_FALSE(std::filesystem::exists(f.cache("w1") / "glide"));
    CHECK(std::filesystem::exists(f.cache("w1") / "stomp" / "1" / "manifest.json"));
    bool recorded = false;
    for (const audit::Record& r : f.records()) {
        recorded |= r.entry.kind == "worker-reply" && r.entry.peer == "w1" &&
                    record_detail(r, "error") == "refused";
    }
    CHECK(recorded);
}

TEST_CASE("workers: the model cache keeps only a bundle whose digest and signature verify",
          "[coordinator][workers]") {
    test::TempDir dir;
    auto site = net::generate_identity();
    auto other = net::generate_identity();
    REQUIRE(site.ok());
    REQUIRE(other.ok());
    test::write_walk_model(dir / "model", "glide", 3);
    auto manifest = util::read_file(dir / "model" / "manifest.json", 1 << 20);
    auto weights = util::read_file(dir / "model" / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    auto signed_bundle = bundle::sign_bundle(*manifest, *weights, site->signing_secret,
                                             site->public_identity.signing_key, "clinic-b", 1000);
    REQUIRE(signed_bundle.ok());
    const std::string stream =
        signed_bundle->manifest + signed_bundle->signature + signed_bundle->weights;
    net::mdp::ModelRef wanted{"glide", 1, util::sha256_hex(signed_bundle->manifest)};
    net::mdp::ModelChunk facts;
    facts.model = wanted;
    facts.site = "clinic-b";
    facts.site_key = util::to_hex(site->public_identity.signing_key);
    facts.manifest_bytes = signed_bundle->manifest.size();
    facts.signature_bytes = signed_bundle->signature.size();
    facts.weights_bytes = signed_bundle->weights.size();
    const auto cache = dir / "cache";

    // Another digest than the job names: refused, nothing written.
    net::mdp::ModelRef elsewhere = wanted;
    elsewhere.manifest_sha256 = std::string(64, '0');
    Status mismatch = coord::store_fetched_model(cache, elsewhere, facts, stream);
    CHECK(mismatch.code() == StatusCode::kPermissionDenied);
    CHECK_THAT(mismatch.message(), Catch::Contains("job names"));
    CHECK_FALSE(std::filesystem::exists(cache / "glide"));
    // Signed by someone else than the site: refused.
    net::mdp::ModelChunk forged = facts;
    forged.site_key = util::to_hex(other->public_identity.signing_key);
    CHECK_FALSE(coord::store_fetched_model(cache, wanted, forged, stream).ok());
    CHECK_FALSE(std::filesystem::exists(cache / "glide"));
    // Weights changed under a valid manifest: refused.
    std::string flipped = stream;
    flipped[flipped.size() - 5] ^= 0x40;
    CHECK_FALSE(coord::store_fetched_model(cache, wanted, facts, flipped).ok());
    CHECK_FALSE(coord::is_cached(cache, wanted));

    REQUIRE(coord::store_fetched_model(cache, wanted, facts, stream).ok());
    CHECK(coord::is_cached(cache, wanted));
    CHECK_FALSE(coord::is_cached(cache, elsewhere));
    CHECK(read_text(cache / "glide" / "1" / "weights.safetensors") == *weights);
}

namespace {

// The default logger's lines at info and above while this lives (the worker's and the
// server's, all in this process). Made before any thread logs, gone after they stopped.
class CapturedLog {
public:
    CapturedLog()
        : sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(4096)),
          level_(spdlog::default_logger()->level()) {
        spdlog::default_logger()->sinks().push_back(sink_);
        spdlog::default_logger()->set_level(spdlog::level::info);
    }
    ~CapturedLog() {
        auto& sinks = spdlog::default_logger()->sinks();
        sinks.erase(std::remove(sinks.begin(), sinks.end(), sink_), sinks.end());
        spdlog::default_logger()->set_level(level_);
    }
    CapturedLog(const CapturedLog&) = delete;
    CapturedLog& operator=(const CapturedLog&) = delete;
    std::string text() const {
        std::string out;
        for (const std::string& line : sink_->last_formatted()) out += line;
        return out;
    }

private:
    std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
    spdlog::level::level_enum level_;
};

std::vector<audit::Record> store_records(const test::ServerFixture& server) {
    auto report = audit::verify_log(coord::StorePaths{server.store()}.audit_log(), true);
    REQUIRE(report.ok());
    return report->parsed;
}

// The first record after `after_seq` that `match` accepts, waiting up to 60 s (a guard: what
// is waited for comes within seconds).
std::optional<audit::Record> wait_for(const test::ServerFixture& server, int64_t after_seq,
                                      const std::function<bool(const audit::Record&)>& match) {
    for (auto guard = std::chrono::steady_clock::now() + 60s;
         std::chrono::steady_clock::now() < guard; std::this_thread::sleep_for(20ms)) {
        for (const audit::Record& r : store_records(server)) {
            if (r.seq > after_seq && match(r)) return r;
        }
    }
    return std::nullopt;
}

// Publishes a walk model of `style` (test::write_walk_model, which test::walk_bvh motions fit)
// signed by `site`.
void publish_walk_model(test::ServerFixture& server, const test::TempDir& dir,
                        const test::Peer& site, const std::string& style, uint64_t seed) {
    test::write_walk_model(dir / style, style, seed);
    auto manifest = util::read_file(dir / style / "manifest.json", 1 << 20);
    auto weights = util::read_file(dir / style / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    auto b = bundle::sign_bundle(*manifest, *weights, site.identity.signing_secret,
                                 site.identity.public_identity.signing_key, site.name,
                                 test::g_next_published_at += 1000);
    REQUIRE(b.ok());
    REQUIRE(test::publish_bundle(
                server, site, test::SignedBundle{b->style, b->manifest, b->signature, b->weights})
                .ok());
}

// An in-process coordinator whose own threads run transfers on a real TransferService (counted),
// with two published walk models (stomp by clinic-a, glide by clinic-b), a client "viewer" and a
// worker key "w1" whose `coordinator worker` runs in a thread of this process once started.
class InProcessFederation {
public:
    // `configure` (if given) changes the server's options before it starts.
    explicit InProcessFederation(std::function<void(coord::ServerOptions&)> configure = {})
        : site_a(server.add_peer("clinic-a", coord::Role::kSite)),
          site_b(server.add_peer("clinic-b", coord::Role::kSite)),
          viewer(server.add_peer("viewer", coord::Role::kClient)),
          w1(server.add_peer("w1", coord::Role::kWorker)),
          registry_(coord::StorePaths{server.store()}.models()),
          transfers_(registry_, 4) {
        // No result re-run unless a test asks (which results are is random).
        server.start_options = [configure = std::move(configure)](coord::ServerOptions& options) {
            options.limits.worker_recheck_share = 0.0;
            if (configure) configure(options);
        };
        server.start(coord::make_bundle_validator(),
                     [this](const net::TransferRequest& request, std::string_view bvh,
                            const coord::RegistryEntry& from, const coord::RegistryEntry& to,
                            const coord::TransferControl& control) {
                         ++coordinator_runs;
                         if (before_coordinator_run) before_coordinator_run();
                         return transfers_.run(request, bvh, from, to, control);
                     });
        publish_walk_model(server, dir, site_a, "stomp", 1);
        publish_walk_model(server, dir, site_b, "glide", 2);
    }
    ~InProcessFederation() {
        stop_ = true;
        if (worker_.joinable()) worker_.join();
        (void)server.stop();
    }

    // Starts w1's worker and waits for its READY; returns that record's seq.
    int64_t start_worker() {
        coord::WorkerOptions options;
        options.endpoint = server.endpoint();
        options.identity = w1.identity;
        options.coordinator_curve_public = server.coordinator_key().curve_public;
        options.cache = dir / "cache-w1";
        worker_ = std::thread(
            [this, options] { (void)coord::run_worker(options, [this] { return stop_.load(); }); });
        auto ready = wait_for(server, 0, [](const audit::Record& r) {
            return r.entry.kind == "worker-ready" && r.entry.peer == "w1" &&
                   r.entry.decision == "accepted";
        });
        REQUIRE(ready.has_value());
        return ready->seq;
    }

    // A 4-step transfer stomp -> glide of a 90-frame walk, with a receipt, as `viewer`.
    net::TransferRequest request() const {
        net::TransferRequest r;
        r.from_style = "stomp";
        r.to_style = "glide";
        r.steps = 4;
        r.seed = 5;
        r.want_receipt = true;
        return r;
    }
    Result<net::ClientReply> transfer(const net::TransferRequest& r) {
        return server.client(viewer).call(r, motion, 120s, false);
    }

    test::TempDir dir;
    test::ServerFixture server;
    test::Peer site_a, site_b, viewer, w1;
    const std::string motion = test::walk_bvh(90);
    std::atomic<int> coordinator_runs{0};  // transfers run by the coordinator's own threads
    // Called on the coordinator's thread as each of its transfers starts (set before any runs).
    std::function<void()> before_coordinator_run;

private:
    coord::Registry registry_;
    coord::TransferService transfers_;
    std::atomic<bool> stop_{false};
    std::thread worker_;
};

// The records of `kind` whose detail names request `request_seq`.
std::vector<audit::Record> records_of(const test::ServerFixture& server, const std::string& kind,
                                      int64_t request_seq) {
    std::vector<audit::Record> out;
    for (const audit::Record& r : store_records(server)) {
        if (r.entry.kind == kind && record_detail(r, "request_seq") == std::to_string(request_seq))
            out.push_back(r);
    }
    return out;
}

}  // namespace

TEST_CASE("workers: told DISCONNECT for a cancelled job, a worker rejoins at once and says why",
          "[coordinator][workers]") {
    test::TempDir dir;
    CapturedLog log;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    auto viewer = server.add_peer("viewer", coord::Role::kClient);
    auto w1 = server.add_peer("w1", coord::Role::kWorker);
    server.start(coord::make_bundle_validator());
    test::write_walk_model(dir / "stomp", "stomp", 1);
    {
        auto manifest = util::read_file(dir / "stomp" / "manifest.json", 1 << 20);
        auto weights = util::read_file(dir / "stomp" / "weights.safetensors", 1 << 30);
        REQUIRE(manifest.ok());
        REQUIRE(weights.ok());
        auto b = bundle::sign_bundle(*manifest, *weights, site.identity.signing_secret,
                                     site.identity.public_identity.signing_key, site.name,
                                     test::g_next_published_at += 1000);
        REQUIRE(b.ok());
        REQUIRE(
            test::publish_bundle(
                server, site, test::SignedBundle{b->style, b->manifest, b->signature, b->weights})
                .ok());
    }

    // A worker whose reconnect delay is an hour: it can only be back in time if it rejoins at
    // once.
    coord::WorkerOptions options;
    options.endpoint = server.endpoint();
    options.identity = w1.identity;
    options.coordinator_curve_public = server.coordinator_key().curve_public;
    options.cache = dir / "cache";
    options.reconnect_initial = std::chrono::hours(1);
    options.reconnect_max = std::chrono::hours(1);
    std::atomic<bool> stop{false};
    std::thread worker([&] { (void)coord::run_worker(options, [&] { return stop.load(); }); });
    auto is_ready = [](const audit::Record& r) {
        return r.entry.kind == "worker-ready" && r.entry.peer == "w1";
    };
    auto ready = wait_for(server, 0, is_ready);
    REQUIRE(ready.has_value());

    // A client asks for a long transfer and hangs up once the worker has it.
    {
        zmq::context_t context(1);
        zmq::socket_t dealer(context, zmq::socket_type::dealer);
        net::ClientOptions client;
        client.endpoint = server.endpoint();
        client.identity = viewer.identity;
        client.coordinator_curve_public = server.coordinator_key().curve_public;
        net::configure_dealer(dealer, client);
        dealer.set(zmq::sockopt::immediate, 0);  // queue the request until connected
        dealer.set(zmq::sockopt::linger, 0);
        dealer.connect(server.endpoint());
        net::TransferRequest request;
        request.from_style = "stomp";
        request.to_style = "stomp";
        request.method = "vanilla";
        request.steps = 1000;
        std::vector<std::string> frames = net::encode_request({1, request, test::walk_bvh(300)});
        for (size_t i = 0; i < frames.size(); ++i) {
            dealer.send(zmq::buffer(frames[i]),
                        i + 1 < frames.size() ? zmq::send_flags::sndmore : zmq::send_flags::none);
        }
        auto handed = wait_for(server, ready->seq, [](const audit::Record& r) {
            return r.entry.kind == "worker-request" && r.entry.peer == "w1";
        });
        REQUIRE(handed.has_value());
        ready = handed;
    }  // the client's connection closes here

    // The broker cancels the job and says DISCONNECT; the worker abandons it and is READY again.
    auto ready_again = wait_for(server, ready->seq, is_ready);
    CHECK(ready_again.has_value());
    stop = true;
    worker.join();
    REQUIRE(server.stop().ok());
    const std::string text = log.text();
    INFO(text);
    CHECK_THAT(text, Catch::Contains("said DISCONNECT while job") &&
                         Catch::Contains("connecting again now"));
    CHECK_THAT(text, !Catch::Contains("no word from the coordinator"));
}

TEST_CASE(
    "workers: a transfer between two adapters of one base runs on a worker, which "
    "fetches the base first",
    "[coordinator][workers][integration][adapter]") {
    Federation f;
    f.add("consortium", "site");
    f.add("clinic-a", "site");
    f.add("clinic-b", "site");
    f.add("viewer", "client");
    f.add("w1", "worker");
    f.serve();
    // A base of two public synthetic styles (briefly trained: this tests the path, not quality),
    // and one adapter per clinic.
    auto synth = [&](const std::filesystem::path& out, const std::string& style, int seed) {
        auto made = run("synth_motion", {"--out", out.string(), "--style", style, "--clips", "3",
                                         "--seed", std::to_string(seed), "--frames", "120"});
        INFO(made.err);
        REQUIRE(made.exit_code == 0);
    };
    synth(f.dir() / "public" / "proud", "proud", 1);
    synth(f.dir() / "public" / "sneaky", "sneaky", 2);
    synth(f.dir() / "data-a", "tired", 3);
    synth(f.dir() / "data-b", "stiff", 4);
    const auto base = f.dir() / "base";
    auto pretrained = run("site_trainer", {"pretrain", "--data", (f.dir() / "public").string(),
                                           "--out", base.string(), "--name", "mocap-base",
                                           "--steps", "20", "--batch", "8", "--seed", "1"});
    INFO(pretrained.err);
    REQUIRE(pretrained.exit_code == 0);
    auto publish = [&](const std::filesystem::path& model, const std::string& site) {
        auto published = run("site_trainer", {"publish", "--model", model.string(), "--key",
                                              (f.keys(site) / "site.key").string(), "--coordinator",
                                              f.endpoint(), "--coordinator-key", f.pub()});
        INFO(published.err);
        REQUIRE(published.exit_code == 0);
    };
    publish(base, "consortium");
    for (const auto& [style, site, data] : {std::make_tuple("tired", "clinic-a", "data-a"),
                                            std::make_tuple("stiff", "clinic-b", "data-b")}) {
        const auto model = f.dir() / ("adapter-" + std::string(style));
        auto trained = run("site_trainer",
                           {"train", "--base", base.string(), "--data", (f.dir() / data).string(),
                            "--style", style, "--out", model.string(), "--steps", "4", "--batch",
                            "8", "--checkpoint-every", "0"});
        INFO(trained.err);
        REQUIRE(trained.exit_code == 0);
        publish(model, site);
    }
    // The listing names each adapter's base.
    auto models = run("coordinator", {"models", "--store", f.store().string()});
    CHECK_THAT(models.out,
               Catch::Contains("tired/1") && Catch::Contains("adapter of base mocap-base"));

    const auto motion = f.dir() / "data-a" / "tired_000.bvh";
    REQUIRE(std::filesystem::exists(motion));
    auto transfer = [&](const std::string& from, const std::string& to,
                        const std::filesystem::path& out, bool remote) {
        std::vector<std::string> args = {
            "transfer", "--from",     from,      "--to", to,       "--motion", motion.string(),
            "--out",    out.string(), "--steps", "4",    "--seed", "3"};
        if (remote) {
            for (const std::string& a :
                 {std::string("--connect"), f.endpoint(), std::string("--key"),
                  (f.keys("viewer") / "site.key").string(), std::string("--coordinator-key"),
                  f.pub()}) {
                args.push_back(a);
            }
        } else {
            args.push_back("--store");
            args.push_back(f.store().string());
        }
        return run("coordinator", args);
    };
    auto local = transfer("tired", "stiff", f.dir() / "local.bvh", false);
    INFO(local.err);
    REQUIRE(local.exit_code == 0);

    f.start_worker("w1");
    f.wait_ready("w1");
    auto remote = transfer("tired", "stiff", f.dir() / "remote.bvh", true);
    INFO(remote.err);
    REQUIRE(remote.exit_code == 0);
    // The worker's bytes are the local transfer's: one model, the same bridge.
    CHECK(read_text(f.dir() / "remote.bvh") == read_text(f.dir() / "local.bvh"));
    std::map<std::string, int> by_place;
    for (const auto& [request, place] : ran_on(f.report())) ++by_place[place];
    CHECK(by_place["worker w1"] == 1);
    CHECK(std::filesystem::exists(f.cache("w1") / "mocap-base" / "1" / "weights.safetensors"));
    CHECK(std::filesystem::exists(f.cache("w1") / "tired" / "1" / "manifest.sig"));

    // A base is not a style: refused with the reason, before any work.
    auto as_style = transfer("mocap-base", "stiff", f.dir() / "refused.bvh", true);
    CHECK(as_style.exit_code != 0);
    CHECK_THAT(as_style.err, Catch::Contains("is a base model, not a style"));
}

TEST_CASE("workers: a transfer that asks for coordinator-only execution never reaches a worker",
          "[coordinator][workers][privacy]") {
    InProcessFederation f;
    const int64_t ready_seq = f.start_worker();

    // Asked without it, the transfer goes to the idle worker: the coordinator runs nothing.
    auto on_worker = f.transfer(f.request());
    REQUIRE(on_worker.ok());
    const auto& worker_result = std::get<net::TransferReply>(on_worker->body);
    CHECK(f.coordinator_runs == 0);
    CHECK(records_of(f.server, "worker-request", worker_result.audit_seq).size() == 1);

    // Asked with it, while the same worker is connected and idle again: the coordinator's own
    // thread runs it, the worker is sent nothing and fetches nothing, and the bytes are the same.
    net::TransferRequest own = f.request();
    own.coordinator_only = true;
    auto on_coordinator = f.transfer(own);
    REQUIRE(on_coordinator.ok());
    const auto& own_result = std::get<net::TransferReply>(on_coordinator->body);
    CHECK(f.coordinator_runs == 1);
    CHECK(on_coordinator->payload == on_worker->payload);
    CHECK(records_of(f.server, "worker-request", own_result.audit_seq).empty());
    int64_t requests_to_worker = 0;
    int64_t fetches_after = 0;
    std::optional<audit::Record> asked;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.seq == own_result.audit_seq) asked = r;
        if (r.entry.kind == "worker-request") ++requests_to_worker;
        if (r.entry.kind == "model-fetch" && r.seq > own_result.audit_seq) ++fetches_after;
        if (r.entry.kind == "transfer-reply" &&
            record_detail(r, "request_seq") == std::to_string(own_result.audit_seq)) {
            CHECK(record_detail(r, "worker").empty());
        }
    }
    CHECK(requests_to_worker == 1);  // the first transfer's
    CHECK(fetches_after == 0);
    REQUIRE(asked.has_value());  // the request's record says what was asked
    CHECK(record_detail(*asked, "coordinator_only") == "true");
    CHECK(asked->seq > ready_seq);
}

TEST_CASE(
    "workers: a transfer of a style or a client the operator keeps from workers never reaches "
    "a worker",
    "[coordinator][workers][privacy]") {
    InProcessFederation f([](coord::ServerOptions& options) {
        options.no_workers_for_styles = {"glide"};
        options.no_workers_for_clients = {"auditor"};
    });
    publish_walk_model(f.server, f.dir, f.site_a, "trot", 3);
    const test::Peer auditor = f.server.add_peer("auditor", coord::Role::kClient);
    f.start_worker();
    // The request record of a transfer, and whether a worker was sent it.
    auto request_record = [&f](int64_t seq) {
        for (const audit::Record& r : store_records(f.server)) {
            if (r.seq == seq) return r;
        }
        FAIL("no record " << seq);
        return audit::Record{};
    };

    // A transfer no rule names goes to the idle worker: the worker is there and takes jobs.
    net::TransferRequest allowed = f.request();
    allowed.to_style = "trot";
    auto on_worker = f.transfer(allowed);
    REQUIRE(on_worker.ok());
    const auto& worker_result = std::get<net::TransferReply>(on_worker->body);
    CHECK(f.coordinator_runs == 0);
    CHECK(records_of(f.server, "worker-request", worker_result.audit_seq).size() == 1);
    CHECK(std::get<net::TransferReply>(on_worker->body).receipt->worker == "w1");

    // To a style kept from workers: the coordinator's own thread runs it, the idle worker is
    // sent nothing, and the request's record names the rule.
    auto to_glide = f.transfer(f.request());
    REQUIRE(to_glide.ok());
    const auto& glide_result = std::get<net::TransferReply>(to_glide->body);
    CHECK(f.coordinator_runs == 1);
    CHECK(records_of(f.server, "worker-request", glide_result.audit_seq).empty());
    CHECK(glide_result.receipt->worker.empty());
    CHECK_THAT(record_detail(request_record(glide_result.audit_seq), "no_workers"),
               Catch::Contains("style 'glide'"));
    // From it, the same.
    net::TransferRequest from_glide = f.request();
    from_glide.from_style = "glide";
    from_glide.to_style = "stomp";
    auto back = f.transfer(from_glide);
    REQUIRE(back.ok());
    CHECK(f.coordinator_runs == 2);
    CHECK(std::get<net::TransferReply>(back->body).receipt->worker.empty());

    // A client kept from workers: its transfer of styles no rule names runs on the coordinator,
    // with the bytes the worker gave the other client for the same request.
    auto by_auditor = f.server.client(auditor).call(allowed, f.motion, 120s, false);
    REQUIRE(by_auditor.ok());
    const auto& auditor_result = std::get<net::TransferReply>(by_auditor->body);
    CHECK(f.coordinator_runs == 3);
    CHECK(records_of(f.server, "worker-request", auditor_result.audit_seq).empty());
    CHECK(auditor_result.receipt->worker.empty());
    CHECK(by_auditor->payload == on_worker->payload);
    CHECK_THAT(record_detail(request_record(auditor_result.audit_seq), "no_workers"),
               Catch::Contains("client 'auditor'"));
    int64_t requests_to_worker = 0;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.entry.kind == "worker-request") ++requests_to_worker;
    }
    CHECK(requests_to_worker == 1);
}

TEST_CASE("workers: the receipt of a worker-run transfer names the worker and verifies",
          "[coordinator][workers][receipt]") {
    InProcessFederation f;
    f.start_worker();
    const net::TransferRequest asked = f.request();
    auto reply = f.transfer(asked);
    REQUIRE(reply.ok());
    const auto& result = std::get<net::TransferReply>(reply->body);
    REQUIRE(result.receipt.has_value());
    const net::TransferReceipt& receipt = *result.receipt;
    CHECK(f.coordinator_runs == 0);  // the worker ran it
    CHECK(receipt.worker == "w1");
    CHECK(receipt.worker_key == net::signing_key_hex(f.w1.identity.public_identity.signing_key));
    // ... and carries w1's own signature of the result: the motion sent, the styles, the bytes.
    CHECK(net::worker_result_signature_valid(net::worker_result_of(receipt),
                                             receipt.worker_signature,
                                             f.w1.identity.public_identity.signing_key));
    CHECK(receipt.motion_sha256 == util::sha256_hex(f.motion));
    CHECK(receipt.output_sha256 == util::sha256_hex(reply->payload));
    // The client's check (the pinned coordinator key, the bytes sent and received) passes ...
    const auto& coordinator_key = f.server.coordinator_key().signing_key;
    CHECK(net::check_transfer_receipt(receipt, coordinator_key, f.motion, reply->payload, asked,
                                      "viewer")
              .ok());
    // ... and so does an auditor's against the log (`coordinator audit verify --expect`), whose
    // reply record names the same worker; a receipt naming another does not.
    const std::vector<audit::Record> records = store_records(f.server);
    CHECK(coord::check_expectation(receipt, records, coordinator_key).ok());
    net::TransferReceipt other = receipt;
    other.worker = "w2";
    CHECK_FALSE(net::transfer_receipt_signature_valid(other, coordinator_key));
    // Even signed with the coordinator's own key, a receipt naming another worker is not what
    // the log says.
    auto secret = net::read_secret_identity(coord::StorePaths{f.server.store()}.secret_key());
    REQUIRE(secret.ok());
    REQUIRE(net::sign_transfer_receipt(other, secret->signing_secret).ok());
    REQUIRE(net::transfer_receipt_signature_valid(other, coordinator_key));
    Status mismatch = coord::check_expectation(other, records, coordinator_key);
    CHECK(mismatch.code() == StatusCode::kCorrupt);
    CHECK_THAT(mismatch.message(), Catch::Contains("is not the transfer reply the receipt"));
    // Nor is one whose worker signature is not w1's over this result, even under the
    // coordinator's signature: an auditor tells a coordinator that swapped the bytes.
    net::TransferReceipt swapped = receipt;
    auto by_coordinator =
        net::sign_worker_result(net::worker_result_of(swapped), secret->signing_secret);
    REQUIRE(by_coordinator.ok());
    swapped.worker_signature = *by_coordinator;
    REQUIRE(net::sign_transfer_receipt(swapped, secret->signing_secret).ok());
    CHECK(coord::check_expectation(swapped, records, coordinator_key).code() ==
          StatusCode::kCorrupt);
    CHECK(net::check_transfer_receipt(swapped, coordinator_key, f.motion, reply->payload, asked,
                                      "viewer")
              .code() == StatusCode::kCorrupt);

    // The coordinator's own run names no worker, and verifies the same way.
    net::TransferRequest own = asked;
    own.coordinator_only = true;
    auto local = f.transfer(own);
    REQUIRE(local.ok());
    const net::TransferReceipt& local_receipt = *std::get<net::TransferReply>(local->body).receipt;
    CHECK(local_receipt.worker.empty());
    CHECK(local_receipt.worker_key.empty());
    CHECK(net::check_transfer_receipt(local_receipt, coordinator_key, f.motion, local->payload, own,
                                      "viewer")
              .ok());
    CHECK(coord::check_expectation(local_receipt, store_records(f.server), coordinator_key).ok());
}

namespace {

// A worker of the test's own making: a raw CURVE DEALER speaking MDP (common/net/mdp.h) with a
// registered worker key, which says READY, heartbeats when told to and answers a job only when
// told what to answer (a hung worker, or one that lies).
class RawWorker {
public:
    RawWorker(const test::Peer& key, const test::ServerFixture& server)
        : raw_(key, server), secret_(key.identity.signing_secret) {
        send(net::mdp::WorkerMessage{
            net::mdp::Command::kReady, std::string(net::mdp::kTransferService), "", {}});
    }
    void heartbeat() { send(net::mdp::WorkerMessage{net::mdp::Command::kHeartbeat, "", "", {}}); }
    // Waits (up to a minute: a guard, what is waited for comes within seconds) for the next
    // message from the broker of `command`, skipping others; false if none came. A REQUEST's job
    // token and header are kept for reply().
    bool wait_for(net::mdp::Command command) {
        for (auto guard = std::chrono::steady_clock::now() + 60s;
             std::chrono::steady_clock::now() < guard;) {
            zmq::pollitem_t item{raw_.socket.handle(), 0, ZMQ_POLLIN, 0};
            zmq::poll(&item, 1, 100ms);
            if ((item.revents & ZMQ_POLLIN) == 0) continue;
            std::vector<zmq::message_t> parts;
            (void)zmq::recv_multipart(raw_.socket, std::back_inserter(parts));
            std::vector<std::string> frames;
            for (const zmq::message_t& part : parts) frames.push_back(part.to_string());
            std::vector<std::string_view> views(frames.begin(), frames.end());
            auto decoded = net::mdp::decode(views);
            REQUIRE(decoded.ok());
            const auto* message = std::get_if<net::mdp::WorkerMessage>(&*decoded);
            if (message == nullptr || message->command != command) continue;
            if (command == net::mdp::Command::kRequest) {
                REQUIRE(message->body.size() == 3);
                job_ = message->job;
                auto header = net::mdp::decode_job_header(message->body[0]);
                REQUIRE(header.ok());
                header_ = *header;
                motion_sha256_ = util::sha256_hex(message->body[2]);
            }
            return true;
        }
        return false;
    }
    // Answers the job last received with a transfer result that echoes its record and model
    // versions, carrying `bvh` whatever it is, signed as a worker signs it (with this worker's
    // key, or with `signer`'s).
    void reply(const std::string& bvh, const bundle::Ed25519SecretKey* signer = nullptr) {
        auto signature = net::sign_worker_result(
            net::WorkerResult{header_.request_seq, motion_sha256_, header_.from.style,
                              header_.from.version, header_.to.style, header_.to.version,
                              util::sha256_hex(bvh), static_cast<int64_t>(bvh.size())},
            signer != nullptr ? *signer : secret_);
        REQUIRE(signature.ok());
        reply_with(bvh, *signature);
    }
    // The same result with `signature` as its last frame (none when empty).
    void reply_with(const std::string& bvh, const std::string& signature) {
        std::vector<std::string> inner =
            net::encode_reply({1,
                               net::TransferReply{header_.from.version, header_.to.version,
                                                  header_.request_seq, std::nullopt},
                               bvh});
        REQUIRE(inner.size() == 2);
        std::vector<std::string_view> body{inner[0], inner[1]};
        if (!signature.empty()) body.emplace_back(signature);
        send(net::mdp::WorkerMessage{net::mdp::Command::kReply, "", job_, body});
    }

private:
    void send(const net::mdp::WorkerMessage& message) { raw_.send(net::mdp::encode(message)); }
    test::RawPeer raw_;
    bundle::Ed25519SecretKey secret_;
    std::string job_;
    net::mdp::JobHeader header_;
    std::string motion_sha256_;
};

}  // namespace

TEST_CASE(
    "workers: a hung worker's job is taken back and completes on the coordinator within "
    "its deadline plus grace",
    "[coordinator][workers][limits]") {
    // The server's clock moves only when the test steps it, so "within the deadline plus grace"
    // is a reading of that clock, not of how fast the machine is.
    util::ManualClock clock;
    constexpr auto kDeadline = std::chrono::seconds(10);
    constexpr auto kGrace = std::chrono::seconds(30);
    InProcessFederation f([&clock, kDeadline, kGrace](coord::ServerOptions& options) {
        options.clock = &clock;
        options.limits.transfer_deadline = kDeadline;
        options.limits.worker_grace = kGrace;
    });
    RawWorker hung(f.w1, f.server);
    auto ready = wait_for(f.server, 0, [](const audit::Record& r) {
        return r.entry.kind == "worker-ready" && r.entry.peer == "w1";
    });
    REQUIRE(ready.has_value());

    auto pending = std::async(std::launch::async, [&] { return f.transfer(f.request()); });
    REQUIRE(hung.wait_for(net::mdp::Command::kRequest));  // the job is the hung worker's
    // Up to its deadline the worker keeps its job: it heartbeats every second of the server's
    // clock and answers nothing. Each step waits for the broker's own heartbeat at the new time.
    for (int second = 1; second <= 10; ++second) {
        hung.heartbeat();
        clock.advance(std::chrono::seconds(1));
        REQUIRE(hung.wait_for(net::mdp::Command::kHeartbeat));
    }
    CHECK(f.coordinator_runs == 0);
    // Just past its deadline the broker takes the job back and drops the worker, and the
    // coordinator's thread runs it with the grace on top: as it starts, the clock jumps to a
    // second before the deadline plus grace, and the transfer still completes.
    f.before_coordinator_run = [&clock, kGrace] {
        clock.advance(kGrace - std::chrono::seconds(1) - std::chrono::milliseconds(1));
    };
    clock.advance(std::chrono::milliseconds(1));
    CHECK(hung.wait_for(net::mdp::Command::kDisconnect));
    auto reply = pending.get();
    REQUIRE(reply.ok());
    CHECK(f.coordinator_runs == 1);
    const auto& result = std::get<net::TransferReply>(reply->body);
    REQUIRE(result.receipt.has_value());
    CHECK(result.receipt->worker.empty());  // the coordinator ran it

    // The same bytes as the coordinator's own run of the same request.
    f.before_coordinator_run = {};
    net::TransferRequest own = f.request();
    own.coordinator_only = true;
    auto again = f.transfer(own);
    REQUIRE(again.ok());
    CHECK(again->payload == reply->payload);

    // The log: the worker lost its job with a strike; the coordinator sent the reply.
    std::optional<audit::Record> lost, sent;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.entry.kind == "worker-lost" && r.entry.peer == "w1") lost = r;
        if (r.entry.kind == "transfer-reply" && r.entry.decision == "sent" &&
            record_detail(r, "request_seq") == std::to_string(result.audit_seq)) {
            sent = r;
        }
    }
    REQUIRE(lost.has_value());
    CHECK(record_detail(*lost, "taken_back") == "true");
    CHECK(record_detail(*lost, "strikes") == "1");
    CHECK_THAT(lost->entry.reason, Catch::Contains("no reply by its job's deadline"));
    REQUIRE(sent.has_value());
    CHECK(record_detail(*sent, "worker").empty());
}

TEST_CASE(
    "workers: a worker returning another job's bytes is caught by the re-run check and "
    "revoked",
    "[coordinator][workers][integrity]") {
    InProcessFederation f([](coord::ServerOptions& options) {
        options.limits.worker_recheck_share = 1.0;  // every result is checked
    });
    // Another job (the same length of walk, in another phase), run by the coordinator: the bytes
    // the worker will hand back.
    net::TransferRequest other = f.request();
    other.coordinator_only = true;
    auto earlier = f.server.client(f.viewer).call(other, test::walk_bvh(90, 0.5), 120s, false);
    REQUIRE(earlier.ok());
    const std::string stolen = earlier->payload;

    RawWorker liar(f.w1, f.server);
    auto ready = wait_for(f.server, 0, [](const audit::Record& r) {
        return r.entry.kind == "worker-ready" && r.entry.peer == "w1";
    });
    REQUIRE(ready.has_value());
    const net::TransferRequest asked = f.request();
    auto pending = std::async(std::launch::async, [&] { return f.transfer(asked); });
    REQUIRE(liar.wait_for(net::mdp::Command::kRequest));
    liar.reply(stolen);  // the right record and versions, another job's motion

    // The client gets the coordinator's own bytes of its request, not the stolen ones.
    auto reply = pending.get();
    REQUIRE(reply.ok());
    CHECK(reply->payload != stolen);
    net::TransferRequest own = asked;
    own.coordinator_only = true;
    auto reference = f.transfer(own);
    REQUIRE(reference.ok());
    CHECK(reply->payload == reference->payload);
    const auto& result = std::get<net::TransferReply>(reply->body);
    REQUIRE(result.receipt.has_value());
    CHECK(result.receipt->worker.empty());  // the coordinator's run is what the client got
    CHECK(f.coordinator_runs == 3);         // the other job, the re-run, the reference

    // The worker is revoked on the allowlist (before the client had its answer) and dropped.
    auto sites = coord::read_site_list(coord::StorePaths{f.server.store()}.sites());
    REQUIRE(sites.ok());
    const coord::SiteEntry* w1 = sites->find_name("w1");
    REQUIRE(w1 != nullptr);
    CHECK(w1->revoked);
    // The log says why: the check failed with both digests, then the revocation.
    std::optional<audit::Record> check, revoke;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.entry.kind == "worker-check") check = r;
        if (r.entry.kind == "sites-revoke") revoke = r;
    }
    REQUIRE(check.has_value());
    CHECK(check->entry.peer == "w1");
    CHECK(check->entry.decision == "failed");
    CHECK(record_detail(*check, "request_seq") == std::to_string(result.audit_seq));
    CHECK(record_detail(*check, "worker_sha256") == util::sha256_hex(stolen));
    CHECK(check->entry.sha256 == util::sha256_hex(reply->payload));
    REQUIRE(revoke.has_value());
    CHECK(revoke->seq > check->seq);
    CHECK(record_detail(*revoke, "name") == "w1");
    auto dropped = wait_for(f.server, check->seq, [](const audit::Record& r) {
        return r.entry.kind == "worker-lost" && r.entry.peer == "w1";
    });
    // (Whichever sees the revocation first, the broker or the server closing the key's
    // connections, and possibly before the revocation's own record.)
    CHECK(dropped.has_value());
}

TEST_CASE("workers: a worker result that passes the re-run check is the worker's in the receipt",
          "[coordinator][workers][integrity]") {
    InProcessFederation f(
        [](coord::ServerOptions& options) { options.limits.worker_recheck_share = 1.0; });
    f.start_worker();
    const net::TransferRequest asked = f.request();
    auto reply = f.transfer(asked);
    REQUIRE(reply.ok());
    CHECK(f.coordinator_runs == 1);  // the re-run
    const auto& result = std::get<net::TransferReply>(reply->body);
    REQUIRE(result.receipt.has_value());
    CHECK(result.receipt->worker == "w1");
    CHECK(coord::check_expectation(*result.receipt, store_records(f.server),
                                   f.server.coordinator_key().signing_key)
              .ok());
    std::optional<audit::Record> check;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.entry.kind == "worker-check") check = r;
    }
    REQUIRE(check.has_value());
    CHECK(check->entry.decision == "accepted");
    auto sites = coord::read_site_list(coord::StorePaths{f.server.store()}.sites());
    REQUIRE(sites.ok());
    CHECK_FALSE(sites->find_name("w1")->revoked);
}

TEST_CASE(
    "workers: a result without the worker's valid signature is refused, the worker struck, "
    "and the job runs on the coordinator",
    "[coordinator][workers][integrity]") {
    InProcessFederation f;
    auto stranger = net::generate_identity();
    REQUIRE(stranger.ok());
    // The first result carries no signature, the second one signed by another key; the bytes
    // are those a worker would return, so only the signature is wrong.
    net::TransferRequest own = f.request();
    own.coordinator_only = true;
    auto reference = f.transfer(own);
    REQUIRE(reference.ok());
    for (const bool unsigned_result : {true, false}) {
        CAPTURE(unsigned_result);
        const int runs_before = f.coordinator_runs;
        const int64_t after = store_records(f.server).back().seq;
        RawWorker worker(f.w1, f.server);
        auto ready = wait_for(f.server, after, [](const audit::Record& r) {
            return r.entry.kind == "worker-ready" && r.entry.peer == "w1";
        });
        REQUIRE(ready.has_value());
        auto pending = std::async(std::launch::async, [&] { return f.transfer(f.request()); });
        REQUIRE(worker.wait_for(net::mdp::Command::kRequest));
        if (unsigned_result) {
            worker.reply_with(reference->payload, "");
        } else {
            worker.reply(reference->payload, &stranger->signing_secret);
        }
        CHECK(worker.wait_for(net::mdp::Command::kDisconnect));  // dropped

        // The client still gets its transfer, from the coordinator's own run, under a receipt
        // that names no worker.
        auto reply = pending.get();
        REQUIRE(reply.ok());
        CHECK(f.coordinator_runs == runs_before + 1);  // the job, taken from the worker
        CHECK(reply->payload == reference->payload);
        const auto& result = std::get<net::TransferReply>(reply->body);
        REQUIRE(result.receipt.has_value());
        CHECK(result.receipt->worker.empty());
        CHECK(coord::check_expectation(*result.receipt, store_records(f.server),
                                       f.server.coordinator_key().signing_key)
                  .ok());
        // The log: the worker's reply refused with the reason and a strike.
        std::optional<audit::Record> refused;
        for (const audit::Record& r : records_of(f.server, "worker-reply", result.audit_seq)) {
            if (r.entry.decision == "refused") refused = r;
        }
        REQUIRE(refused.has_value());
        CHECK(refused->entry.peer == "w1");
        CHECK(record_detail(*refused, "strikes") == (unsigned_result ? "1" : "2"));
        CHECK_THAT(refused->entry.reason,
                   Catch::Contains(unsigned_result ? "carries no signature"
                                                   : "does not verify with its registered key"));
        for (const audit::Record& r : records_of(f.server, "transfer-reply", result.audit_seq)) {
            CHECK(record_detail(r, "worker").empty());
        }
    }
}

TEST_CASE(
    "workers: a signed result not on the motion's skeleton, of another length or not a BVH is "
    "refused and the job runs on the coordinator",
    "[coordinator][workers][integrity]") {
    InProcessFederation f;  // no re-run: the result's shape alone must catch these
    net::TransferRequest own = f.request();
    own.coordinator_only = true;
    auto reference = f.transfer(own);
    REQUIRE(reference.ok());
    // A real transfer of another motion on the same skeleton, 30 frames longer.
    auto longer = f.server.client(f.viewer).call(own, test::walk_bvh(120), 120s, false);
    REQUIRE(longer.ok());
    // The reference with one joint renamed: the same frames on another rig.
    auto header = motion::read_bvh_header(reference->payload, "reference");
    REQUIRE(header.ok());
    REQUIRE(header->joints > 2);
    std::string renamed = reference->payload;
    const std::string joint = "JOINT " + header->joint_names[1];
    const size_t at = renamed.find(joint);
    REQUIRE(at != std::string::npos);
    renamed.replace(at, joint.size(), "JOINT Renamed");
    // The reference padded with blank lines to far more bytes than its frames take.
    const std::string padded = reference->payload + std::string(4u << 20, '\n');

    struct Case {
        const char* what;
        std::string bytes;
        const char* reason;
    };
    const std::vector<Case> cases = {
        {"another skeleton", renamed, "not on the skeleton of the motion sent"},
        {"another length", longer->payload, "frames at 30 fps; the motion sent makes 90"},
        {"not a BVH", "HIERARCHY\nnothing of the kind\n", "not a valid BVH file"},
        {"too large", padded, "a motion of that size can take"},
    };
    for (const Case& c : cases) {
        CAPTURE(c.what);
        const int runs_before = f.coordinator_runs;
        const int64_t after = store_records(f.server).back().seq;
        RawWorker worker(f.w1, f.server);
        REQUIRE(wait_for(f.server, after, [](const audit::Record& r) {
                    return r.entry.kind == "worker-ready" && r.entry.peer == "w1";
                }).has_value());
        auto pending = std::async(std::launch::async, [&] { return f.transfer(f.request()); });
        REQUIRE(worker.wait_for(net::mdp::Command::kRequest));
        worker.reply(c.bytes);  // validly signed: only its shape is wrong
        CHECK(worker.wait_for(net::mdp::Command::kDisconnect));
        auto reply = pending.get();
        REQUIRE(reply.ok());
        CHECK(f.coordinator_runs == runs_before + 1);
        CHECK(reply->payload == reference->payload);
        const auto& result = std::get<net::TransferReply>(reply->body);
        std::optional<audit::Record> refused;
        for (const audit::Record& r : records_of(f.server, "worker-reply", result.audit_seq)) {
            if (r.entry.decision == "refused") refused = r;
        }
        REQUIRE(refused.has_value());
        CHECK_THAT(refused->entry.reason, Catch::Contains(c.reason));
        CHECK_THAT(refused->entry.reason, Catch::Contains("runs on the coordinator"));
    }
}

TEST_CASE("admission: one client's maximum-cost transfers cannot starve another client",
          "[coordinator][limits]") {
    // The estimate of one maximum transfer (1000 steps, path guidance 4, 9000 frames) between
    // two of the test's models, from a copy of one (the same shapes, so the same weights size).
    test::TempDir probe;
    test::write_walk_model(probe / "m", "m", 1);
    const Result<int64_t> clip = coord::model_clip_frames(probe / "m");
    REQUIRE(clip.ok());
    const auto weights_bytes =
        static_cast<double>(std::filesystem::file_size(probe / "m" / "weights.safetensors"));
    net::TransferRequest heaviest;
    heaviest.from_style = "stomp";
    heaviest.to_style = "glide";
    heaviest.steps = 1000;
    heaviest.path_guidance = 4.0;
    const std::string long_walk = test::walk_bvh(9000);
    const auto header = motion::read_bvh_header(long_walk, "the long walk");
    REQUIRE(header.ok());
    const double one =
        coord::estimate_transfer_cost(heaviest, *header, 30.0, *clip, 2.0 * weights_bytes / 4.0)
            .units;
    REQUIRE(one > 1.0);
    // Room for one such transfer per client, not two: what the bound is for. (The count bound,
    // max_transfers_per_client, would let the client hold both of the coordinator's threads.)
    const auto bound = static_cast<int64_t>(1.5 * one);
    REQUIRE(coord::ServerLimits{}.max_transfers_per_client >= 2);
    InProcessFederation f(
        [bound](coord::ServerOptions& options) { options.limits.max_cost_per_client = bound; });
    const test::Peer heavy = f.server.add_peer("heavy", coord::Role::kClient);

    // The heavy client's first transfer holds one of the coordinator's two threads until the
    // test ends it (the hook throws: the transfer fails), so its cost stays counted meanwhile.
    std::promise<void> entered;
    std::future<void> running = entered.get_future();
    std::promise<void> release;
    std::shared_future<void> released = release.get_future().share();
    std::atomic<int> runs{0};
    f.before_coordinator_run = [&entered, released, &runs] {
        if (runs++ != 0) return;
        entered.set_value();
        (void)released.wait_for(60s);  // a guard: the test releases it within seconds
        throw std::runtime_error("ended by the test");
    };
    auto first = std::async(std::launch::async, [&] {
        net::Client connection = f.server.client(heavy);
        return connection.call(heaviest, long_walk, 120s, false);
    });
    REQUIRE(running.wait_for(60s) == std::future_status::ready);

    // Its second maximum transfer, on another connection, is refused naming the bound ...
    net::Client second_connection = f.server.client(heavy);
    auto second = second_connection.call(heaviest, long_walk, 120s, false);
    REQUIRE_FALSE(second.ok());
    CHECK(second.status().code() == StatusCode::kUnavailable);
    CHECK_THAT(second.status().message(), Catch::Contains("'heavy' already has transfers"));
    CHECK_THAT(second.status().message(),
               Catch::Contains("max_cost_per_client = " + std::to_string(bound)));
    // ... and the other client's transfer runs on the other thread and completes meanwhile.
    auto other = f.transfer(f.request());
    REQUIRE(other.ok());
    CHECK(runs == 2);

    release.set_value();
    auto ended = first.get();
    CHECK_FALSE(ended.ok());
    // Once its first is answered, its cost no longer counts: the heavy client is served again.
    auto again = second_connection.call(f.request(), f.motion, 120s, false);
    CHECK(again.ok());

    // The log: the refusal with its reason, the accepted transfers with their estimates.
    std::optional<audit::Record> refused, accepted;
    for (const audit::Record& r : store_records(f.server)) {
        if (r.entry.kind != "transfer" || r.entry.peer != "heavy") continue;
        if (r.entry.decision == "refused") refused = r;
        if (r.entry.decision == "accepted" && !accepted) accepted = r;
    }
    REQUIRE(refused.has_value());
    CHECK_THAT(refused->entry.reason, Catch::Contains("max_cost_per_client"));
    REQUIRE(accepted.has_value());
    CHECK(record_detail(*accepted, "cost") == std::to_string(std::llround(one)));
}
