#include "common/io/safetensors.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <string>

#include "common/io/safetensors_torch.h"
#include "tests/test_support.h"

using sb::bundle::DType;
using sb::bundle::parse_safetensors;

namespace {

// A file assembled by hand exactly as the format describes it, with `header` as the JSON.
std::string make_file(const std::string& header, const std::string& data) {
    std::string out(8, '\0');
    uint64_t n = header.size();
    std::memcpy(out.data(), &n, 8);
    return out + header + data;
}

// "{" + members + "}" (built by appending: GCC 12 misreads "literal" + string as an overflow).
std::string object(const std::string& members) {
    std::string text = "{";
    text += members;
    text += "}";
    return text;
}

std::string floats(std::initializer_list<float> values) {
    std::string s(values.size() * 4, '\0');
    std::memcpy(s.data(), values.begin(), s.size());
    return s;
}

std::string error_of(const std::string& file) {
    auto parsed = parse_safetensors(file);
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == sb::StatusCode::kCorrupt);
    return parsed.status().message();
}

}  // namespace

TEST_CASE("safetensors: a file written by the format's rules parses to its tensors", "[bundle]") {
    // What the reference implementation writes for {"b": [[1, 2]], "a": [3]} (F32).
    std::string header =
        R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
        R"("b":{"dtype":"F32","shape":[1,2],"data_offsets":[4,12]},"__metadata__":{"format":"pt"}})";
    std::string file =
        make_file(header + std::string((8 - header.size() % 8) % 8, ' '), floats({3, 1, 2}));
    auto parsed = parse_safetensors(file);
    REQUIRE(parsed.ok());
    REQUIRE(parsed->tensors.size() == 2);
    CHECK(parsed->tensors[0].name == "a");
    CHECK(parsed->tensors[1].shape == std::vector<int64_t>{1, 2});
    CHECK(parsed->metadata.at("format") == "pt");

    auto tensors = sb::bundle::deserialize_tensors(file);
    REQUIRE(tensors.ok());
    CHECK(torch::equal(tensors->at("b"), torch::tensor({{1.0f, 2.0f}})));
    CHECK(torch::equal(tensors->at("a"), torch::tensor({3.0f})));
}

TEST_CASE("safetensors: tensors round-trip and identical weights give identical bytes",
          "[bundle]") {
    torch::manual_seed(1);
    sb::bundle::TensorMap first = {{"z.weight", torch::randn({3, 5})},
                                   {"a.bias", torch::randn({7})},
                                   {"m.steps", torch::arange(4, torch::kLong)},
                                   {"scalar", torch::tensor(2.5)},
                                   {"empty", torch::empty({0, 4})}};
    sb::bundle::TensorMap second;
    for (auto it = first.rbegin(); it != first.rend(); ++it) second[it->first] = it->second.clone();

    auto bytes = sb::bundle::serialize_tensors(first, {{"style", "walk"}});
    auto again = sb::bundle::serialize_tensors(second, {{"style", "walk"}});
    REQUIRE(bytes.ok());
    REQUIRE(again.ok());
    CHECK(*bytes == *again);

    uint64_t header_length = 0;
    std::memcpy(&header_length, bytes->data(), 8);
    CHECK(header_length % 8 == 0);  // data section aligned

    auto header = parse_safetensors(*bytes);
    REQUIRE(header.ok());
    // Data order is name order.
    std::vector<std::string> names;
    for (const auto& t : header->tensors) {
        if (t.byte_size() > 0) names.push_back(t.name);
    }
    CHECK(names == std::vector<std::string>{"a.bias", "m.steps", "scalar", "z.weight"});

    auto back = sb::bundle::deserialize_tensors(*bytes);
    REQUIRE(back.ok());
    REQUIRE(back->size() == first.size());
    for (const auto& [name, tensor] : first) {
        INFO(name);
        CHECK(back->at(name).scalar_type() == tensor.scalar_type());
        CHECK(back->at(name).sizes() == tensor.sizes());
        CHECK(torch::equal(back->at(name), tensor));
    }
}

TEST_CASE("safetensors: files save atomically and load back", "[bundle]") {
    sb::test::TempDir dir;
    sb::bundle::TensorMap tensors = {{"w", torch::randn({4, 4})}};
    REQUIRE(sb::bundle::save_tensors(dir / "weights.safetensors", tensors).ok());
    auto loaded = sb::bundle::load_tensors(dir / "weights.safetensors");
    REQUIRE(loaded.ok());
    CHECK(torch::equal(loaded->at("w"), tensors.at("w")));
    auto missing = sb::bundle::load_tensors(dir / "nope.safetensors");
    CHECK_FALSE(missing.ok());
}

TEST_CASE("safetensors: the reader refuses every lie about sizes and offsets", "[bundle]") {
    std::string one = floats({1, 2});
    auto entry = [](const std::string& name, const std::string& dtype, const std::string& shape,
                    const std::string& offsets) {
        std::string text = "\"";
        text += name;
        text += "\":{\"dtype\":\"" + dtype + "\",\"shape\":" + shape;
        text += ",\"data_offsets\":" + offsets + "}";
        return text;
    };
    CHECK(parse_safetensors(make_file(object(entry("a", "F32", "[2]", "[0,8]")), one)).ok());

    SECTION("too short for the length") {
        CHECK_THAT(error_of("abc"), Catch::Contains("too short"));
    }
    SECTION("header length beyond the file") {
        std::string file = make_file("{}", "");
        uint64_t n = 1000;
        std::memcpy(file.data(), &n, 8);
        CHECK_THAT(error_of(file), Catch::Contains("runs past the end"));
    }
    SECTION("absurd header length is refused before anything is read") {
        std::string file(8, '\xff');
        CHECK_THAT(error_of(file), Catch::Contains("exceeds the limit"));
    }
    SECTION("header that is not an object") {
        CHECK_THAT(error_of(make_file("[1,2]", "")), Catch::Contains("JSON object"));
    }
    SECTION("garbage after the header object") {
        CHECK_THAT(error_of(make_file("{}x", "")), Catch::Contains("header"));
    }
    SECTION("unknown dtype") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F31", "[2]", "[0,8]")), one)),
                   Catch::Contains("unknown dtype 'F31'"));
    }
    SECTION("shape that does not match the bytes") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[3]", "[0,8]")), one)),
                   Catch::Contains("does not match"));
        CHECK_THAT(error_of(make_file(object(entry("a", "F64", "[2]", "[0,8]")), one)),
                   Catch::Contains("does not match"));
    }
    SECTION("shape whose product overflows") {
        std::string shape = "[4611686018427387904,4611686018427387904,4]";
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", shape, "[0,8]")), one)),
                   Catch::Contains("does not match"));
    }
    SECTION("negative dimension") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[-2]", "[0,8]")), one)),
                   Catch::Contains("non-negative"));
    }
    SECTION("offsets past the data") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[4]", "[0,16]")), one)),
                   Catch::Contains("truncated"));
    }
    SECTION("trailing bytes after the last tensor") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[2]", "[0,8]")), one + "xy")),
                   Catch::Contains("trailing bytes"));
    }
    SECTION("overlapping tensors") {
        std::string h =
            object(entry("a", "F32", "[2]", "[0,8]") + "," + entry("b", "F32", "[1]", "[4,8]"));
        CHECK_THAT(error_of(make_file(h, one)), Catch::Contains("overlaps"));
    }
    SECTION("a gap between tensors") {
        std::string h =
            object(entry("a", "F32", "[1]", "[0,4]") + "," + entry("b", "F32", "[1]", "[8,12]"));
        CHECK_THAT(error_of(make_file(h, one + floats({3}))), Catch::Contains("gap"));
    }
    SECTION("data that does not start at offset 0") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[1]", "[4,8]")), one)),
                   Catch::Contains("gap"));
    }
    SECTION("reversed offsets") {
        CHECK_THAT(error_of(make_file(object(entry("a", "F32", "[0]", "[8,0]")), one)),
                   Catch::Contains("begin <= end"));
    }
    SECTION("duplicate tensor names") {
        std::string h =
            object(entry("a", "F32", "[1]", "[0,4]") + "," + entry("a", "F32", "[1]", "[4,8]"));
        CHECK_THAT(error_of(make_file(h, one)), Catch::Contains("duplicate"));
    }
    SECTION("unexpected field in an entry") {
        std::string h = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8],"x":1}})";
        CHECK_THAT(error_of(make_file(h, one)), Catch::Contains("unexpected field 'x'"));
    }
    SECTION("names outside the charset") {
        CHECK_THAT(error_of(make_file(object(entry("a/../b", "F32", "[2]", "[0,8]")), one)),
                   Catch::Contains("tensor name"));
    }
    SECTION("metadata that is not string to string") {
        std::string h = object(entry("a", "F32", "[2]", "[0,8]") + R"(,"__metadata__":{"k":1})");
        CHECK_THAT(error_of(make_file(h, one)), Catch::Contains("__metadata__"));
    }
}

TEST_CASE("safetensors: the writer refuses what the reader would refuse", "[bundle]") {
    std::string data(8, '\0');
    std::map<std::string, sb::bundle::TensorBytes> bad_size = {{"a", {DType::kF32, {3}, data}}};
    CHECK_FALSE(sb::bundle::write_safetensors(bad_size).ok());
    std::map<std::string, sb::bundle::TensorBytes> bad_name = {{"a b", {DType::kF32, {2}, data}}};
    CHECK_FALSE(sb::bundle::write_safetensors(bad_name).ok());
}

TEST_CASE("safetensors: the header validates from the file's first bytes and its size",
          "[bundle]") {
    sb::bundle::TensorMap tensors = {{"w", torch::randn({4, 4})}, {"b", torch::randn({4})}};
    auto bytes = sb::bundle::serialize_tensors(tensors);
    REQUIRE(bytes.ok());
    auto head_size = sb::bundle::safetensors_head_size(*bytes);
    REQUIRE(head_size.ok());
    std::string_view head = std::string_view(*bytes).substr(0, *head_size);
    auto header = sb::bundle::parse_safetensors_header(head, bytes->size());
    REQUIRE(header.ok());
    bool same_tensors = header->tensors == parse_safetensors(*bytes)->tensors;
    CHECK(same_tensors);
    // A wrong file size is a truncated or padded file.
    CHECK_FALSE(sb::bundle::parse_safetensors_header(head, bytes->size() - 4).ok());
    CHECK_FALSE(sb::bundle::parse_safetensors_header(head, bytes->size() + 4).ok());
    // Fewer bytes than the header needs.
    auto short_head =
        sb::bundle::parse_safetensors_header(head.substr(0, head.size() - 1), bytes->size());
    REQUIRE_FALSE(short_head.ok());
    CHECK_THAT(short_head.status().message(), Catch::Contains("need the first"));
}
