// The operator commands (init, sites, styles, models, audit) called in process: run_x returns
// the report a command prints, print() renders it.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/net/identity.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/commands/commands.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;
using namespace sb::coord;

namespace {

// A peer's site.pub in `dir`, as `site_trainer keygen` writes it; returns its path.
fs::path make_peer_key(const fs::path& dir) {
    const net::SecretIdentity identity = net::generate_identity().value();
    REQUIRE(net::write_identity(dir, "site", identity).ok());
    return dir / "site.pub";
}

std::string printed(const auto& report, bool json) {
    std::ostringstream out;
    print(report, json, out);
    return out.str();
}

}  // namespace

TEST_CASE("coordinator commands: init, sites add and sites list in process", "[coordinator]") {
    test::TempDir dir;
    const fs::path store = dir / "store";
    const InitReport init = run_init({store, {}}).value();
    // The printed fingerprint is the one of the key file peers are given.
    CHECK(init.public_key == store / "keys" / "coordinator.pub");
    CHECK(init.fingerprint == net::fingerprint(net::read_public_identity(init.public_key).value()));
    // A second init does not overwrite the keys of the first.
    CHECK_FALSE(run_init({store, {}}).ok());

    const fs::path pub = make_peer_key(dir / "clinic");
    const SitesAddReport added = run_sites_add({store, "clinic-a", pub, "site"}).value();
    CHECK(added.entry.name == "clinic-a");
    CHECK(added.fingerprint == net::fingerprint(net::read_public_identity(pub).value()));

    // The name rule's one message; nothing is registered.
    const auto bad = run_sites_add({store, "Clinic B", make_peer_key(dir / "b"), "site"});
    REQUIRE_FALSE(bad.ok());
    CHECK(bad.status().code() == StatusCode::kInvalidArgument);
    CHECK(bad.status().message() ==
          "--name \"Clinic B\" is not a valid name (1 to 64 of a-z, 0-9, '_' and '-', starting "
          "with a letter or digit)");
    CHECK_FALSE(run_sites_add({store, "clinic-c", pub, "auditor"}).ok());

    REQUIRE(run_styles_assign({store, "happy", "clinic-a"}).ok());
    const SitesListReport listed = run_sites_list({store}).value();
    REQUIRE(listed.list.sites.size() == 1);
    const json::Value sites = json::parse(printed(listed, /*json=*/true)).value();
    const json::Value& first = sites.find("sites")->as_array().at(0);
    CHECK(first.find("name")->as_string() == "clinic-a");
    CHECK(first.find("fingerprint")->as_string() == added.fingerprint);
    CHECK(first.find("assigned_styles")->as_array().at(0).as_string() == "happy");
    CHECK_THAT(printed(listed, false), Catch::Contains("clinic-a  site  active since"));

    const SitesRevokeReport revoked = run_sites_revoke({store, "clinic-a"}).value();
    CHECK(revoked.entry.revoked);
    CHECK(run_sites_list({store}).value().list.sites.at(0).revoked);

    const ModelsReport models = run_models({store}).value();
    CHECK(models.entries.empty());
    CHECK(printed(models, false) == "no models in " + (store / "models").string() + "\n");
}

TEST_CASE("coordinator commands: audit verify reports a broken chain and a wrong receipt",
          "[coordinator]") {
    test::TempDir dir;
    const fs::path store = dir / "store";
    REQUIRE(run_init({store, {}}).ok());
    REQUIRE(run_sites_add({store, "clinic-a", make_peer_key(dir / "a"), "site"}).ok());
    REQUIRE(run_sites_add({store, "app", make_peer_key(dir / "c"), "client"}).ok());

    const AuditVerifyReport good = run_audit_verify({store, ""}).value();
    CHECK(good.verdict().ok());
    CHECK(good.verified.records == 2);
    CHECK_THAT(printed(good, false), Catch::StartsWith("audit log ok: 2 records, last hash"));

    // A receipt of record 1 matches its hash, and a made-up one does not.
    const audit::VerifyReport kept = audit::verify_log(store / "audit.log", true).value();
    const std::string receipt = "1:" + kept.parsed.at(0).hash;
    CHECK(run_audit_verify({store, receipt}).value().verdict().ok());
    const AuditVerifyReport wrong = run_audit_verify({store, "1:" + std::string(64, '0')}).value();
    CHECK_FALSE(wrong.verdict().ok());
    CHECK_THAT(wrong.receipt_problem, Catch::Contains("another hash than the statement"));
    CHECK(json::parse(printed(wrong, true)).value().find("ok")->as_bool() == false);
    CHECK(run_audit_verify({store, "one"}).status().code() == StatusCode::kInvalidArgument);

    // Rewrite one character of the first record: the chain breaks at line 1, the report still
    // comes back (the command prints it, then exits 1 with the verdict).
    std::string log = util::read_file(store / "audit.log", 1 << 20).value();
    const size_t at = log.find("clinic-a");
    REQUIRE(at != std::string::npos);
    log[at] = 'C';
    std::ofstream(store / "audit.log", std::ios::binary | std::ios::trunc) << log;
    const AuditVerifyReport broken = run_audit_verify({store, ""}).value();
    CHECK(broken.verdict().code() == StatusCode::kCorrupt);
    CHECK(broken.verified.bad_line == 1);
    CHECK(printed(broken, false).empty());
    const AuditReportReport summary = run_audit_report({store}).value();
    CHECK(summary.summary.find("chain_ok")->as_bool() == false);
    CHECK_THAT(printed(summary, false), Catch::StartsWith("WARNING: the chain breaks at line 1"));
}
