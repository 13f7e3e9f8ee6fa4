// The README's main job, shortened (--quick): examples/quickstart.sh must run to the end, leave
// no process behind and write what it says it writes, and its audit report must show that only
// signed bundles crossed the boundary: the consortium's public base, and from each clinic one DP
// adapter of that base (its base digest and epsilon named).
#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;

namespace {

fs::path source_root() { return SB_SOURCE_DIR; }
fs::path build_root() { return test::executable("site_trainer").parent_path().parent_path(); }

bool is_png(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    char magic[8] = {};
    in.read(magic, 8);
    return in.gcount() == 8 && std::string(magic, 8) == std::string("\x89PNG\r\n\x1a\n", 8);
}

// True when nobody holds the coordinator's serve lock, i.e. no `coordinator serve` is left.
bool serve_lock_free(const fs::path& lock) {
    const int fd = ::open(lock.c_str(), O_RDWR);
    if (fd < 0) return true;
    const bool free = ::flock(fd, LOCK_EX | LOCK_NB) == 0;
    ::close(fd);
    return free;
}

// The auditor's page shows exactly the records of `audit report --json` (`report`) for the store.
void check_audit_page(const fs::path& page_file, const json::Value& report) {
    auto page = util::read_file(page_file, 8 << 20);
    REQUIRE(page.ok());
    const std::string open = "<script type=\"application/json\" id=\"sb-data\">";
    const size_t begin = page.value().find(open);
    REQUIRE(begin != std::string::npos);
    const size_t end = page.value().find("</script>", begin);
    REQUIRE(end != std::string::npos);
    auto data = json::parse(page.value().substr(begin + open.size(), end - begin - open.size()));
    REQUIRE(data.ok());
    const json::Value* shown = data.value().find("report");
    REQUIRE(shown != nullptr);
    CHECK(*shown == report);
}

}  // namespace

TEST_CASE("quickstart --quick runs a base, three clinics' adapters, a coordinator and a client",
          "[e2e][quickstart]") {
    test::TempDir dir("sbquick");
    const fs::path out = dir / "out";
    const auto run = test::run_process(
        {"/bin/bash", (source_root() / "examples/quickstart.sh").string(), "--quick", "--no-build",
         "--build-dir", build_root().string(), "--out", out.string()});
    INFO(run.out.substr(run.out.size() > 4000 ? run.out.size() - 4000 : 0));
    INFO(run.err.substr(run.err.size() > 4000 ? run.err.size() - 4000 : 0));
    REQUIRE(run.exit_code == 0);

    const fs::path store = out / "coordinator/store";
    CHECK(serve_lock_free(store / "serve.lock"));
    CHECK_FALSE(fs::exists(store / "serve.endpoint"));

    // The base and three verified adapters in the registry, one per clinic's style.
    for (const char* style : {"synthetic-base", "neutral", "sneaky", "happy"}) {
        CHECK(fs::exists(store / "models" / style / "1" / "weights.safetensors"));
        CHECK(fs::exists(store / "models" / style / "1" / "manifest.sig"));
    }
    // An adapter's weights are its few tensors, not a model: a small fraction of the base's.
    CHECK(fs::file_size(store / "models/neutral/1/weights.safetensors") * 50 <
          fs::file_size(store / "models/synthetic-base/1/weights.safetensors"));

    // The client's transfers are BVH of the source's length on the source skeleton.
    auto source = motion::read_bvh(*fs::directory_iterator(out / "client/motions"));
    REQUIRE(source.ok());
    int transfers = 0;
    for (const auto& entry : fs::directory_iterator(out / "client/transfers")) {
        auto result = motion::read_bvh(entry.path());
        REQUIRE(result.ok());
        CHECK(result.value().frames() == source.value().frames());
        CHECK(result.value().skeleton.joints.size() == source.value().skeleton.joints.size());
        ++transfers;
    }
    CHECK(transfers == 4);  // neutral -> sneaky, happy; vanilla and KMCG

    int pictures = 0;
    for (const auto& entry : fs::directory_iterator(out / "pictures")) {
        CHECK(is_png(entry.path()));
        ++pictures;
    }
    CHECK(pictures == 4);

    // The web pages, listed in what it prints: the auditor's page, and a motion page per target
    // style when this build embeds three.js (CI, SB_REQUIRE_BROWSER=1, requires it). What they
    // show is tested in a browser (tests/examples/viewer).
    const fs::path pages = out / "pages";
    std::vector<fs::path> expected_pages = {pages / "audit.html"};
    const char* require_browser = std::getenv("SB_REQUIRE_BROWSER");
    if ((require_browser != nullptr && std::string(require_browser) == "1") ||
        fs::exists(pages / "neutral-to-sneaky.html")) {
        expected_pages.push_back(pages / "neutral-to-sneaky.html");
        expected_pages.push_back(pages / "neutral-to-happy.html");
    }
    for (const fs::path& page : expected_pages) {
        INFO(page);
        auto html = util::read_file(page, 8 << 20);
        REQUIRE(html.ok());
        CHECK(html.value().rfind("<!doctype html>", 0) == 0);
        CHECK(html.value().find("<script type=\"application/json\" id=\"sb-data\">{") !=
              std::string::npos);
        CHECK(run.out.find(page.string()) != std::string::npos);
    }

    auto metrics = util::read_file(out / "evaluation/metrics.txt", 1 << 20);
    REQUIRE(metrics.ok());
    CHECK(metrics.value().find("Table 2") != std::string::npos);

    // What crossed the boundary: from each clinic one accepted bundle and nothing else.
    auto report_text = util::read_file(out / "audit-report.json", 1 << 20);
    REQUIRE(report_text.ok());
    auto report = json::parse(report_text.value());
    REQUIRE(report.ok());
    const json::Object& r = report.value().as_object();
    CHECK(r.at("chain_ok").as_bool());

    check_audit_page(pages / "audit.html", report.value());
    const json::Object& sites = r.at("sites").as_object();
    REQUIRE(sites.size() == 4);
    REQUIRE(sites.count("consortium") == 1);
    const json::Array& base_bundles = sites.at("consortium").as_object().at("accepted").as_array();
    REQUIRE(base_bundles.size() == 1);
    const json::Object& base = base_bundles.front().as_object();
    CHECK(base.at("kind").as_string() == "base");
    CHECK(base.at("dp_epsilon").as_string() == "none");  // public data: exempt by the operator
    const std::string base_digest = base.at("base_sha256").as_string();
    CHECK(base_digest.size() == 64);
    for (const char* clinic : {"riverside", "hillcrest", "lakeside"}) {
        INFO(clinic);
        REQUIRE(sites.count(clinic) == 1);
        const json::Array& accepted = sites.at(clinic).as_object().at("accepted").as_array();
        REQUIRE(accepted.size() == 1);
        const json::Object& adapter = accepted.front().as_object();
        CHECK(adapter.at("kind").as_string() == "adapter");
        CHECK(adapter.at("base").as_string() == "synthetic-base");
        CHECK(adapter.at("base_sha256").as_string() == base_digest);
        // The DP guarantee the coordinator checked (it requires epsilon <= 10).
        CHECK_THAT(adapter.at("dp_epsilon").as_string(), Catch::Contains("per file"));
        CHECK(sites.at(clinic).as_object().at("refused").as_array().empty());
        // Besides its publish messages, a clinic only says hello (publish pings first): its
        // pings are on record, counted in its "requests" summary, written when the coordinator
        // stopped (before the report).
        const json::Object& other = r.at("other").as_object();
        const std::string hello = std::string(clinic) + " ping accepted";
        REQUIRE(other.count(hello) == 1);
        CHECK(other.at(hello).as_int() >= 1);
        for (const auto& [key, count] : other) {
            if (key.rfind(std::string(clinic) + " ", 0) == 0) CHECK(key == hello);
        }
    }
    // The text report names each adapter's base.
    auto text = util::read_file(out / "audit-report.txt", 1 << 20);
    REQUIRE(text.ok());
    CHECK(text.value().find("adapter of base synthetic-base " + base_digest.substr(0, 16)) !=
          std::string::npos);
    CHECK(r.at("malformed").as_object().empty());
    CHECK(r.at("refused_connections").as_array().empty());
    CHECK(r.at("clients")
              .as_object()
              .at("physio-app")
              .as_object()
              .at("transfers_accepted")
              .as_int() == 4);
}

TEST_CASE("quickstart stops every process it started on Ctrl-C", "[e2e][quickstart]") {
    test::TempDir dir("sbquickint");
    const fs::path out = dir / "out";
    const fs::path out_log = dir / "quickstart.out";
    const fs::path err_log = dir / "quickstart.err";
    const std::string script = (source_root() / "examples/quickstart.sh").string();
    const std::string build = build_root().string();
    // Its own process group with Ctrl-C's default action, as a terminal's foreground job.
    const pid_t pid = test::spawn_process(
        {"/bin/bash", script, "--quick", "--no-build", "--build-dir", build, "--out", out.string()},
        out_log, err_log, /*own_group=*/true);

    // Wait until the coordinator is serving (then publishing starts), and press Ctrl-C.
    const fs::path endpoint = out / "coordinator/store/serve.endpoint";
    bool serving = false;
    for (int i = 0; i < 6000 && !serving; ++i) {
        serving = fs::exists(endpoint) && fs::file_size(endpoint) > 0;
        if (!serving) ::usleep(50 * 1000);
        int status = 0;
        if (::waitpid(pid, &status, WNOHANG) == pid) FAIL("quickstart ended before serving");
    }
    REQUIRE(serving);
    ::kill(-pid, SIGINT);

    int status = 0;
    REQUIRE(::waitpid(pid, &status, 0) == pid);
    auto out_text = util::read_file(out_log, 1 << 22);
    auto err_text = util::read_file(err_log, 1 << 22);
    INFO((out_text.ok() ? out_text.value() : std::string("(no stdout)")));
    INFO((err_text.ok() ? err_text.value() : std::string("(no stderr)")));
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 130);
    // The coordinator it started is gone (its lock is free, its endpoint file removed) and no
    // other process of the group is left.
    CHECK(serve_lock_free(out / "coordinator/store/serve.lock"));
    CHECK_FALSE(fs::exists(endpoint));
    CHECK(::kill(-pid, 0) != 0);
}
