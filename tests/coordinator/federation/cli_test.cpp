// The federation commands as a user runs them: keygen, init, sites, styles, models, audit.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <fstream>
#include <regex>

#include "common/net/identity.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "tests/test_support.h"

using namespace sb;

namespace {

test::ProcessResult coordinator(std::vector<std::string> args) {
    args.insert(args.begin(), test::executable("coordinator").string());
    return test::run_process(args);
}

test::ProcessResult site_trainer(std::vector<std::string> args) {
    args.insert(args.begin(), test::executable("site_trainer").string());
    return test::run_process(args);
}

std::string fingerprint_in(const std::string& text) {
    std::smatch match;
    std::regex pattern("fingerprint:? ((?:[0-9a-f]{4} ){15}[0-9a-f]{4})");
    if (!std::regex_search(text, match, pattern)) return "";
    return match[1];
}

}  // namespace

TEST_CASE("cli: keygen writes a 0600 secret key and the fingerprint sites add shows",
          "[coordinator][federation][cli]") {
    test::TempDir dir;
    auto keygen = site_trainer({"keygen", "--out", (dir / "keys").string()});
    REQUIRE(keygen.exit_code == 0);
    struct stat info {};
    REQUIRE(::stat((dir / "keys" / "site.key").c_str(), &info) == 0);
    CHECK((info.st_mode & 0777) == 0600);
    std::string printed = fingerprint_in(keygen.out);
    REQUIRE_FALSE(printed.empty());

    auto again = site_trainer({"keygen", "--out", (dir / "keys").string()});
    CHECK(again.exit_code == 1);
    CHECK_THAT(again.err, Catch::Contains("refusing to overwrite"));

    auto store = (dir / "store").string();
    REQUIRE(coordinator({"init", "--store", store}).exit_code == 0);
    auto second_init = coordinator({"init", "--store", store});
    CHECK(second_init.exit_code == 1);
    CHECK_THAT(second_init.err, Catch::Contains("already holds a coordinator store"));

    auto added = coordinator({"sites", "add", "--store", store, "--name", "clinic-a", "--pub",
                              (dir / "keys" / "site.pub").string()});
    REQUIRE(added.exit_code == 0);
    CHECK(fingerprint_in(added.out) == printed);

    auto listed = coordinator({"sites", "list", "--store", store, "--json"});
    REQUIRE(listed.exit_code == 0);
    auto parsed = json::parse(listed.out);
    REQUIRE(parsed.ok());
    const auto& sites = parsed->find("sites")->as_array();
    REQUIRE(sites.size() == 1);
    CHECK(sites[0].find("name")->as_string() == "clinic-a");
    CHECK(sites[0].find("role")->as_string() == "site");
    CHECK(sites[0].find("fingerprint")->as_string() == printed);
    CHECK_FALSE(sites[0].find("revoked")->as_bool());
}

TEST_CASE("cli: the allowlist refuses bad names, duplicates and unknown roles",
          "[coordinator][federation][cli]") {
    test::TempDir dir;
    auto store = (dir / "store").string();
    REQUIRE(coordinator({"init", "--store", store}).exit_code == 0);
    auto identity = net::generate_identity();
    REQUIRE(identity.ok());
    REQUIRE(net::write_identity(dir / "a", "site", *identity).ok());
    auto pub = (dir / "a" / "site.pub").string();

    auto bad_name =
        coordinator({"sites", "add", "--store", store, "--name", "../evil", "--pub", pub});
    CHECK(bad_name.exit_code == 2);
    auto bad_role = coordinator(
        {"sites", "add", "--store", store, "--name", "a", "--pub", pub, "--role", "admin"});
    CHECK(bad_role.exit_code == 2);
    CHECK_THAT(bad_role.err, Catch::Contains("role must be 'site', 'client' or 'worker'"));

    REQUIRE(
        coordinator({"sites", "add", "--store", store, "--name", "a", "--pub", pub}).exit_code ==
        0);
    auto same_key = coordinator({"sites", "add", "--store", store, "--name", "b", "--pub", pub});
    CHECK(same_key.exit_code == 1);
    CHECK_THAT(same_key.err, Catch::Contains("already registered as 'a'"));

    auto revoke = coordinator({"sites", "revoke", "--store", store, "--name", "a"});
    REQUIRE(revoke.exit_code == 0);
    auto unknown = coordinator({"sites", "revoke", "--store", store, "--name", "nobody"});
    CHECK(unknown.exit_code == 1);
    CHECK_THAT(unknown.err, Catch::Contains("no site or client named"));

    auto assign =
        coordinator({"styles", "assign", "--store", store, "--style", "walk", "--site", "a"});
    CHECK(assign.exit_code == 1);  // revoked sites cannot be given styles
    auto not_a_store = coordinator({"models", "--store", (dir / "nowhere").string()});
    CHECK(not_a_store.exit_code == 1);
    CHECK_THAT(not_a_store.err, Catch::Contains("coordinator init"));
}

TEST_CASE("cli: audit verify names the edited record and audit report lists operator actions",
          "[coordinator][federation][cli][fault]") {
    test::TempDir dir;
    auto store = dir / "store";
    REQUIRE(coordinator({"init", "--store", store.string()}).exit_code == 0);
    for (std::string name : {"a", "b", "c"}) {
        auto identity = net::generate_identity();  // keygen's CLI is tested above
        REQUIRE(identity.ok());
        REQUIRE(net::write_identity(dir / name, "site", *identity).ok());
        REQUIRE(coordinator({"sites", "add", "--store", store.string(), "--name", name, "--pub",
                             (dir / name / "site.pub").string()})
                    .exit_code == 0);
    }
    auto verified = coordinator({"audit", "verify", "--store", store.string(), "--json"});
    REQUIRE(verified.exit_code == 0);
    auto report = json::parse(verified.out);
    REQUIRE(report.ok());
    CHECK(report->find("records")->as_int() == 3);
    std::string last_hash = report->find("last_hash")->as_string();

    auto receipt =
        coordinator({"audit", "verify", "--store", store.string(), "--expect", "3:" + last_hash});
    CHECK(receipt.exit_code == 0);
    auto wrong_receipt =
        coordinator({"audit", "verify", "--store", store.string(), "--expect", "2:" + last_hash});
    CHECK(wrong_receipt.exit_code == 1);
    CHECK_THAT(wrong_receipt.err, Catch::Contains("rewritten"));

    auto summary = coordinator({"audit", "report", "--store", store.string(), "--json"});
    REQUIRE(summary.exit_code == 0);
    auto parsed = json::parse(summary.out);
    REQUIRE(parsed.ok());
    CHECK(parsed->find("operator")->as_array().size() == 3);
    CHECK(parsed->find("chain_ok")->as_bool());

    // Edit the second line: verify fails there, with line and seq named.
    auto log = store / "audit.log";
    std::vector<std::string> lines;
    {
        std::ifstream in(log);
        for (std::string line; std::getline(in, line);) lines.push_back(line);
    }
    REQUIRE(lines.size() == 3);
    auto at = lines[1].find("\"name\":\"b\"");
    REQUIRE(at != std::string::npos);
    lines[1].replace(at, 10, "\"name\":\"x\"");
    {
        std::ofstream out(log, std::ios::trunc);
        for (const auto& line : lines) out << line << "\n";
    }
    auto broken = coordinator({"audit", "verify", "--store", store.string()});
    CHECK(broken.exit_code == 1);
    CHECK_THAT(broken.err,
               Catch::Contains("line 2 (seq 2)") && Catch::Contains("hash does not match"));
}
