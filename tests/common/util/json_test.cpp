#include "common/util/json.h"

#include <catch2/catch.hpp>
#include <string>

#include "common/util/utf8.h"

using sb::json::parse;
using sb::json::Value;

TEST_CASE("json: parse then dump is canonical and reads back equal", "[util][json]") {
    auto v = parse(R"( { "b": [1, 2.5, -3e2, true, null], "a": "x\u00e9\n", "c": {} } )");
    REQUIRE(v.ok());
    std::string canonical = sb::json::dump(*v);
    CHECK(canonical == R"({"a":"xé\n","b":[1,2.5,-300.0,true,null],"c":{}})");
    auto again = parse(canonical);
    REQUIRE(again.ok());
    CHECK(*again == *v);
    CHECK(sb::json::dump(*again) == canonical);
}

TEST_CASE("json: integers stay exact, doubles round-trip bit for bit", "[util][json]") {
    auto v = parse(R"([9007199254740993, -9223372036854775808, 0.1, 1e300, 5e-324])");
    REQUIRE(v.ok());
    const auto& a = v->as_array();
    CHECK(a[0].is_int());
    CHECK(a[0].as_int() == 9007199254740993LL);
    CHECK(a[1].as_int() == INT64_MIN);
    CHECK(a[2].as_double() == 0.1);
    auto back = parse(sb::json::dump(*v));
    REQUIRE(back.ok());
    CHECK(*back == *v);
}

TEST_CASE("json: refuses malformed and hostile documents with a position", "[util][json]") {
    const char* bad[] = {
        "",
        "{",
        "[1,]",
        "{\"a\":1,}",
        "{\"a\" 1}",
        "01",
        "1.",
        "-",
        "NaN",
        "Infinity",
        "\"abc",
        "\"\\x\"",
        "\"\\ud800\"",
        "\"\x01\"",
        "[1] 2",
        "{\"a\":1,\"a\":2}",
        "tru",
        "\"\xff\"",
        "\"\xc0\xaf\"",
        "1e999",
    };
    for (const char* text : bad) {
        INFO(text);
        auto v = parse(text);
        CHECK_FALSE(v.ok());
        if (!v.ok()) CHECK(v.status().message().find("line ") != std::string::npos);
    }
    auto dup = parse("{\"style\":1,\n \"style\":2}");
    REQUIRE_FALSE(dup.ok());
    CHECK(dup.status().message() == "line 2, column 2: duplicate key \"style\"");
}

TEST_CASE("json: depth, size and member limits are enforced", "[util][json]") {
    std::string deep(100, '[');
    deep += std::string(100, ']');
    CHECK_FALSE(parse(deep).ok());
    sb::json::ParseOptions small;
    small.max_bytes = 10;
    CHECK_FALSE(parse("[1,2,3,4,5,6]", small).ok());
    small.max_bytes = 1000;
    small.max_members = 3;
    CHECK_FALSE(parse("[1,2,3,4]", small).ok());
    CHECK(parse("[1,2,3]", small).ok());
}

TEST_CASE("json: typed getters name the field and the problem", "[util][json]") {
    auto v = parse(R"({"steps": "ten", "seed": 7, "extra": 1})");
    REQUIRE(v.ok());
    const auto& o = v->as_object();
    auto steps = sb::json::get_int(o, "steps", 0, 100);
    REQUIRE_FALSE(steps.ok());
    CHECK(steps.status().message() == "field 'steps' must be an integer, got string");
    CHECK(sb::json::get_int(o, "seed", 0, 100).value() == 7);
    CHECK_FALSE(sb::json::get_int(o, "seed", 8, 100).ok());
    CHECK_FALSE(sb::json::get_string(o, "missing").ok());
    auto only = sb::json::only_keys(o, {"steps", "seed"}, "manifest");
    REQUIRE_FALSE(only.ok());
    CHECK(only.message() == "manifest: unexpected field 'extra'");
}

TEST_CASE("json: building values and pretty output", "[util][json]") {
    Value v;
    v["name"] = "walk";
    v["count"] = size_t{3};
    v["list"] = sb::json::Array{1.5, 2};
    std::string pretty = sb::json::dump_pretty(v);
    auto back = parse(pretty);
    REQUIRE(back.ok());
    CHECK(*back == v);
    CHECK(pretty.find("\n  \"count\": 3") != std::string::npos);
}

TEST_CASE("json: dump writes valid UTF-8 whatever bytes a string holds", "[util][json]") {
    // A stray continuation byte, a cut 3-byte sequence, an overlong '/', a surrogate, 0xff, and
    // a valid "é" and "€" that must survive untouched.
    std::string bytes = std::string("a\x80") + "b\xe2\x82" + "c\xc0\xaf" + "d\xed\xa0\x80" +
                        "e\xff" + "\xc3\xa9\xe2\x82\xac";
    sb::json::Object o;
    o["k"] = bytes;
    std::string text = sb::json::dump(Value(o));
    auto back = parse(text);  // the parser refuses invalid UTF-8
    REQUIRE(back.ok());
    const std::string& s = back->as_object().at("k").as_string();
    CHECK(s.find("\xc3\xa9\xe2\x82\xac") != std::string::npos);
    CHECK(s.rfind("a\xef\xbf\xbd"
                  "b",
                  0) == 0);
    for (size_t i = 0; i < s.size();) {
        size_t n = sb::util::utf8_sequence_length(s, i);
        REQUIRE(n > 0);
        i += n;
    }
}
