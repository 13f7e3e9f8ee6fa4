#include "coordinator/commands/bulk_manifest.h"

#include <catch2/catch.hpp>

#include "coordinator/commands/bulk_transfer.h"

namespace fs = std::filesystem;
using sb::coord::parse_bulk_manifest;

TEST_CASE("bulk manifest: columns in any order, quoting, comments, defaults", "[coordinator]") {
    const auto m = parse_bulk_manifest(
        "\xEF\xBB\xBF# jobs of study 7\r\n"
        "\r\n"
        "TO,Input,from,output\r\n"
        "tired, walks/a.bvh ,happy,\r\n"
        "# skipped\n"
        "happy,\"/data/with, comma.bvh\",tired,\"say \"\"hi\"\".bvh\"\n"
        "happy,b.bvh,tired,",  // no final line end, empty last field
        "m.csv", "/jobs");
    INFO(m.errors.size());
    REQUIRE(m.errors.empty());
    REQUIRE(m.rows.size() == 3);
    CHECK(m.rows[0].index == 0);
    CHECK(m.rows[0].line == 4);
    CHECK(m.rows[0].input == fs::path("/jobs/walks/a.bvh"));
    CHECK(m.rows[0].from_style == "happy");
    CHECK(m.rows[0].to_style == "tired");
    CHECK(m.rows[0].method.empty());
    CHECK(m.rows[0].output == "a.happy-to-tired.bvh");
    CHECK(m.rows[1].index == 1);
    CHECK(m.rows[1].line == 6);
    CHECK(m.rows[1].input == fs::path("/data/with, comma.bvh"));
    CHECK(m.rows[1].output == "say \"hi\".bvh");
    CHECK(m.rows[2].index == 2);
    CHECK(m.rows[2].output == "b.tired-to-happy.bvh");
}

TEST_CASE("bulk manifest: every malformed line is named with its line", "[coordinator]") {
    const auto m = parse_bulk_manifest(
        "input,from,to,method,output\n"
        "a.bvh,happy,tired,,\n"          // 2: fine
        "b.bvh,happy,tired,\n"           // 3: 4 fields
        "c.bvh,happy,tired,fast,\n"      // 4: unknown method
        "\"d.bvh,happy,tired,,\n"        // 5: unterminated quote
        "e.bvh,happy,tired,,../e.bvh\n"  // 6: output with a directory
        "f.bvh,happy,tired,,f.txt\n"     // 7: output not .bvh
        "a.bvh,happy,tired,kmcg,\n"      // 8: same output as line 2
        ",happy,tired,,\n"               // 9: no input
        "g.bvh,happy,TIRED,,\n"          // 10: style name
        "h\"x.bvh,happy,tired,,\n",      // 11: quote in an unquoted field
        "m.csv", "");
    REQUIRE(m.errors.size() == 9);
    CHECK(m.errors[0] == "m.csv:3: expected 5 fields (input,from,to,method,output), found 4");
    CHECK(m.errors[1].starts_with("m.csv:4: transfer method 'fast' is not one of vanilla"));
    CHECK(m.errors[2].starts_with("m.csv:5: field 1: a quoted field has no closing quote"));
    CHECK(m.errors[3].starts_with("m.csv:6: output '../e.bvh' must be a plain file name"));
    CHECK(m.errors[4] == "m.csv:7: output 'f.txt' must end in .bvh");
    CHECK(m.errors[5].starts_with("m.csv:8: output 'a.happy-to-tired.bvh' is also line 2's"));
    CHECK(m.errors[6] == "m.csv:9: empty input");
    CHECK(m.errors[7].starts_with("m.csv:10: to:"));
    CHECK(m.errors[8].starts_with("m.csv:11: field 1: a quote inside an unquoted field"));
    // The row numbers (what shards select by) count malformed rows too.
    REQUIRE(m.rows.size() == 1);
    CHECK(m.rows[0].index == 0);
}

TEST_CASE("bulk manifest: a header without the required columns or without rows", "[coordinator]") {
    auto m = parse_bulk_manifest("input,from,style\na.bvh,happy,tired\n", "m.csv", "");
    REQUIRE(m.errors.size() == 1);
    CHECK(m.errors[0].starts_with("m.csv:1: header: unknown column 'style'"));
    m = parse_bulk_manifest("# only\n\ninput,to\n", "m.csv", "");
    REQUIRE(m.errors.size() == 1);
    CHECK(m.errors[0].starts_with("m.csv:3: header: no 'from' column"));
    m = parse_bulk_manifest("input,from,to\n\n", "m.csv", "");
    REQUIRE(m.errors.size() == 1);
    CHECK(m.errors[0].starts_with("m.csv: no rows after the header"));
    m = parse_bulk_manifest("", "m.csv", "");
    REQUIRE(m.errors.size() == 1);
    CHECK(m.errors[0].starts_with("m.csv: no header line"));
}

TEST_CASE("bulk shards: I/N parsed and checked", "[coordinator]") {
    const auto shard = sb::coord::parse_shard("3/4");
    REQUIRE(shard.ok());
    CHECK(shard->index == 3);
    CHECK(shard->count == 4);
    for (const char* bad : {"4/4", "-1/4", "0/0", "1", "a/4", "1/4x", "/4"}) {
        INFO(bad);
        CHECK_FALSE(sb::coord::parse_shard(bad).ok());
    }
}
