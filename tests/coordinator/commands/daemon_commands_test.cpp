// The coordinator commands that talk over the network or run as daemons, called in process:
// serve (run_serve on 127.0.0.1 in a thread), audit head against it, worker's and bulk
// transfer's refusals.
#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>
#include <thread>

#include "common/net/identity.h"
#include "common/util/json.h"
#include "coordinator/commands/bulk_transfer.h"
#include "coordinator/commands/commands.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;
using namespace sb::coord;

namespace {

// A peer's key pair in `dir` (site.key, site.pub), as `site_trainer keygen` writes it.
void make_peer_keys(const fs::path& dir) {
    const net::SecretIdentity identity = net::generate_identity().value();
    REQUIRE(net::write_identity(dir, "site", identity).ok());
}

// `coordinator serve` in a thread until the object goes away.
class ServeThread {
public:
    explicit ServeThread(ServeOptions options) {
        thread_ = std::thread([this, options] {
            bool listened = false;
            const Status status = run_serve(
                options, [this] { return stop_.load(); },
                [&](const std::string& endpoint) {
                    listened = true;
                    endpoint_.set_value(endpoint);
                });
            if (!listened) endpoint_.set_value("");
            status_.set_value(status);
        });
    }
    ~ServeThread() {
        stop_ = true;
        thread_.join();
    }
    ServeThread(const ServeThread&) = delete;
    ServeThread& operator=(const ServeThread&) = delete;

    // The bound endpoint; empty when run_serve failed before listening (or had not listened
    // within a minute: a hang guard, not a timing check).
    std::string endpoint() {
        auto ready = endpoint_.get_future();
        return ready.wait_for(std::chrono::minutes(1)) == std::future_status::ready ? ready.get()
                                                                                    : "";
    }
    // Stops the server and returns what run_serve returned.
    Status stop() {
        stop_ = true;
        return status_.get_future().get();
    }

private:
    std::atomic<bool> stop_{false};
    std::promise<std::string> endpoint_;
    std::promise<Status> status_;
    std::thread thread_;
};

}  // namespace

TEST_CASE("coordinator commands: run_serve refuses a bad bind and a missing store",
          "[coordinator]") {
    test::TempDir dir;
    ServeOptions options;
    options.store = dir / "store";
    options.bind = "127.0.0.1:5555";
    const Status bad_bind = run_serve(
        options, [] { return true; }, [](const std::string&) {});
    CHECK(bad_bind.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(bad_bind.message(), Catch::Contains("--bind must be tcp://HOST:PORT"));

    options.bind = "tcp://127.0.0.1:0";
    bool listened = false;
    const Status missing = run_serve(
        options, [] { return true; }, [&](const std::string&) { listened = true; });
    CHECK_FALSE(missing.ok());
    CHECK_THAT(missing.message(), Catch::Contains((dir / "store").string()));
    CHECK_FALSE(listened);
}

TEST_CASE("coordinator commands: audit head from a running serve verifies against the log",
          "[coordinator]") {
    test::TempDir dir;
    const fs::path store = dir / "store";
    REQUIRE(run_init({store, {}}).ok());
    make_peer_keys(dir / "app");
    REQUIRE(run_sites_add({store, "app", dir / "app" / "site.pub", "client"}).ok());

    ServeOptions serve;
    serve.store = store;
    serve.bind = "tcp://127.0.0.1:0";
    serve.workers = 1;
    ServeThread server(serve);
    const std::string endpoint = server.endpoint();
    REQUIRE_THAT(endpoint, Catch::StartsWith("tcp://127.0.0.1:"));

    AuditHeadCommandOptions head;
    head.endpoint = endpoint;
    head.key = dir / "app" / "site.key";
    head.coordinator_key = store / "keys" / "coordinator.pub";
    head.out = dir / "head.json";
    const AuditHeadReport report = run_audit_head(head).value();
    CHECK(report.head.seq >= 2);  // at least init's record and the sites-add record
    CHECK(fs::is_regular_file(dir / "head.json"));
    std::ostringstream text;
    print(report, text);
    CHECK_THAT(text.str(),
               Catch::StartsWith("audit head: record " + std::to_string(report.head.seq) +
                                 ", hash " + report.head.hash));
    CHECK_THAT(text.str(), Catch::EndsWith("(saved to " + (dir / "head.json").string() + ")\n"));

    // The saved head is a statement `audit verify --expect FILE` checks against the chain.
    CHECK(server.stop().ok());
    const AuditVerifyReport verified =
        run_audit_verify({store, (dir / "head.json").string()}).value();
    CHECK(verified.verdict().ok());
    REQUIRE(verified.expectation.has_value());

    // A head is only saved when it verifies with the pinned key: another store's key refuses it.
    REQUIRE(run_init({dir / "other", {}}).ok());
    ServeThread again(serve);
    head.endpoint = again.endpoint();
    REQUIRE_FALSE(head.endpoint.empty());
    head.coordinator_key = dir / "other" / "keys" / "coordinator.pub";
    head.out = dir / "foreign.json";
    head.timeout = std::chrono::seconds(2);
    CHECK_FALSE(run_audit_head(head).ok());
    CHECK_FALSE(fs::exists(dir / "foreign.json"));
}

TEST_CASE("coordinator commands: run_worker refuses a bad endpoint and a missing key",
          "[coordinator]") {
    test::TempDir dir;
    WorkerCommandOptions options;
    options.endpoint = "localhost:5555";
    options.key = dir / "worker.key";
    options.coordinator_key = dir / "coordinator.pub";
    options.cache = dir / "cache";
    const Status bad = run_worker(options, [] { return true; });
    CHECK(bad.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(bad.message(), Catch::Contains("--connect must be tcp://HOST:PORT"));

    options.endpoint = "tcp://127.0.0.1:9";
    const Status no_key = run_worker(options, [] { return true; });
    CHECK_FALSE(no_key.ok());
    CHECK_THAT(no_key.message(), Catch::Contains("worker.key"));
}

TEST_CASE("coordinator commands: bulk transfer of a malformed manifest runs nothing",
          "[coordinator]") {
    test::TempDir dir;
    const fs::path manifest = dir / "rows.csv";
    std::ofstream(manifest) << "input,from,to\nwalk.bvh,happy\nrun.bvh,Happy Style,sad\n";
    BulkTransferOptions options;
    options.manifest_path = manifest.string();
    options.config.store = (dir / "store").string();
    options.config.out_dir = (dir / "out").string();
    const BulkTransferReport report = run_bulk_transfer(options).value();
    CHECK(report.manifest_errors.size() == 2);
    CHECK_THAT(report.manifest_errors.at(0), Catch::Contains("rows.csv:2"));
    CHECK(report.summary.rows.empty());
    CHECK_FALSE(fs::exists(dir / "out"));
    const Status verdict = report.verdict();
    CHECK(verdict.code() == StatusCode::kInvalidArgument);
    CHECK(verdict.message() == manifest.string() +
                                   ": 2 malformed line(s), listed above; fix them and rerun "
                                   "(nothing was transferred)");
}
