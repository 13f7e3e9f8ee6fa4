#include "common/audit/audit_log.h"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/util/fs.h"
#include "tests/test_support.h"

using namespace sb;
using namespace sb::audit;

namespace {

Entry entry(std::string kind, std::string decision = "accepted", std::string reason = "") {
    Entry e;
    e.peer = "clinic-a";
    e.kind = std::move(kind);
    e.size = 42;
    e.decision = std::move(decision);
    e.reason = std::move(reason);
    e.detail["style"] = "walk";
    return e;
}

std::vector<std::string> read_lines(const std::filesystem::path& path) {
    std::ifstream in(path);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(line);
    return lines;
}

void write_lines(const std::filesystem::path& path, const std::vector<std::string>& lines) {
    std::ofstream out(path, std::ios::trunc);
    for (const auto& line : lines) out << line << "\n";
}

// A log of `n` records in a fresh directory.
std::filesystem::path make_log(const test::TempDir& dir, int n) {
    auto path = dir / "audit.log";
    REQUIRE(create_log(path).ok());
    auto log = AuditLog::open(path);
    REQUIRE(log.ok());
    for (int i = 0; i < n; ++i) {
        REQUIRE((*log)->append(entry(i % 2 ? "publish-chunk" : "transfer")).ok());
    }
    return path;
}

}  // namespace

TEST_CASE("audit: appended records form a chain that verifies", "[audit]") {
    test::TempDir dir;
    auto path = dir / "audit.log";
    REQUIRE(create_log(path).ok());
    auto log = AuditLog::open(path);
    REQUIRE(log.ok());
    auto first = (*log)->append(entry("publish-begin"));
    auto second = (*log)->append(entry("publish-commit", "refused", "signature does not verify"));
    REQUIRE(first.ok());
    REQUIRE(second.ok());
    CHECK(first->seq == 1);
    CHECK(second->seq == 2);
    CHECK(first->hash != second->hash);

    auto report = verify_log(path, /*keep_records=*/true);
    REQUIRE(report.ok());
    CHECK(report->ok);
    CHECK(report->records == 2);
    CHECK(report->last_hash == second->hash);
    REQUIRE(report->parsed.size() == 2);
    CHECK(report->parsed[1].entry.reason == "signature does not verify");
    CHECK(report->parsed[1].prev == first->hash);
    CHECK(report->parsed[0].prev == std::string(64, '0'));
    // Payload digest defaults to the digest of nothing.
    CHECK(report->parsed[0].entry.sha256 ==
          "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
}

TEST_CASE("audit: reopening continues the chain", "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 3);
    auto log = AuditLog::open(path);
    REQUIRE(log.ok());
    auto receipt = (*log)->append(entry("ping"));
    REQUIRE(receipt.ok());
    CHECK(receipt->seq == 4);
    auto report = verify_log(path);
    REQUIRE(report.ok());
    CHECK(report->ok);
    CHECK(report->records == 4);
}

TEST_CASE("audit: two writers on one log (server and operator) keep one chain", "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 0);
    auto server = AuditLog::open(path);
    auto operator_log = AuditLog::open(path);
    REQUIRE(server.ok());
    REQUIRE(operator_log.ok());
    for (int i = 0; i < 5; ++i) {
        REQUIRE((*server)->append(entry("ping")).ok());
        REQUIRE((*operator_log)->append(entry("sites-revoke", "recorded")).ok());
    }
    auto report = verify_log(path);
    REQUIRE(report.ok());
    CHECK(report->ok);
    CHECK(report->records == 10);
}

TEST_CASE("audit: editing any line makes verify fail at that record", "[audit]") {
    const int n = 6;
    for (int target = 0; target < n; ++target) {
        for (std::string field :
             {"\"size\":42", "\"decision\":\"accepted\"", "\"style\":\"walk\""}) {
            test::TempDir dir;
            auto path = make_log(dir, n);
            auto lines = read_lines(path);
            REQUIRE(lines.size() == n);
            auto at = lines[target].find(field);
            REQUIRE(at != std::string::npos);
            std::string replacement = field == "\"size\":42" ? "\"size\":43"
                                      : field == "\"decision\":\"accepted\""
                                          ? "\"decision\":\"refused\""
                                          : "\"style\":\"walz\"";
            lines[target].replace(at, field.size(), replacement);
            write_lines(path, lines);
            auto report = verify_log(path);
            REQUIRE(report.ok());
            INFO("edited line " << target + 1 << " field " << field);
            CHECK_FALSE(report->ok);
            CHECK(report->bad_line == target + 1);
            CHECK(report->bad_seq == target + 1);
            CHECK_THAT(report->problem, Catch::Contains("hash does not match"));
        }
    }
}

TEST_CASE("audit: reformatting, removing or reordering lines is detected", "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 4);
    auto original = read_lines(path);

    auto lines = original;
    lines[1].insert(1, " ");
    write_lines(path, lines);
    auto report = verify_log(path);
    REQUIRE(report.ok());
    CHECK(report->bad_line == 2);
    CHECK_THAT(report->problem, Catch::Contains("canonical"));

    lines = original;
    lines.erase(lines.begin() + 1);
    write_lines(path, lines);
    report = verify_log(path);
    REQUIRE(report.ok());
    CHECK(report->bad_line == 2);
    CHECK(report->bad_seq == 2);
    CHECK_THAT(report->problem, Catch::Contains("seq is 3, expected 2"));

    lines = original;
    std::swap(lines[2], lines[3]);
    write_lines(path, lines);
    report = verify_log(path);
    REQUIRE(report.ok());
    CHECK(report->bad_line == 3);
}

TEST_CASE("audit: a torn last line is reported, never appended to, and repaired with a record",
          "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 3);
    {
        std::ofstream out(path, std::ios::app);
        out << R"({"decision":"accepted","detail":{},"ha)";
    }
    auto report = verify_log(path);
    REQUIRE(report.ok());
    CHECK_FALSE(report->ok);
    CHECK(report->torn_tail);
    CHECK(report->bad_line == 4);
    CHECK_THAT(report->problem, Catch::Contains("incomplete last record"));

    auto log = AuditLog::open(path);
    REQUIRE_FALSE(log.ok());
    CHECK_THAT(log.status().message(), Catch::Contains("torn"));

    auto repaired = repair_torn_tail(path);
    REQUIRE(repaired.ok());
    CHECK(*repaired);
    auto side = util::read_file(dir / "audit.log.torn-4", 1 << 20);
    REQUIRE(side.ok());
    CHECK(*side == R"({"decision":"accepted","detail":{},"ha)");

    report = verify_log(path, /*keep_records=*/true);
    REQUIRE(report.ok());
    CHECK(report->ok);
    REQUIRE(report->records == 4);
    CHECK(report->parsed[3].entry.kind == "audit-repair");
    CHECK(report->parsed[3].entry.size == side->size());
    CHECK_THAT(report->parsed[3].entry.reason, Catch::Contains("audit.log.torn-4"));

    // Nothing to repair the second time.
    repaired = repair_torn_tail(path);
    REQUIRE(repaired.ok());
    CHECK_FALSE(*repaired);
}

TEST_CASE("audit: repair refuses a broken chain", "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 3);
    auto lines = read_lines(path);
    lines[0].replace(lines[0].find("\"size\":42"), 9, "\"size\":41");
    write_lines(path, lines);
    auto repaired = repair_torn_tail(path);
    REQUIRE_FALSE(repaired.ok());
    CHECK_THAT(repaired.status().message(), Catch::Contains("line 1"));
}

TEST_CASE("audit: long reasons are cut so records stay bounded", "[audit]") {
    test::TempDir dir;
    auto path = make_log(dir, 0);
    auto log = AuditLog::open(path);
    REQUIRE(log.ok());
    REQUIRE((*log)->append(entry("transfer", "refused", std::string(10000, 'r'))).ok());
    auto report = verify_log(path, true);
    REQUIRE(report.ok());
    REQUIRE(report->ok);
    CHECK(report->parsed[0].entry.reason.size() == kMaxReasonLength + 3);
}
