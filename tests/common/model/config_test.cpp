#include "common/model/config.h"

#include <catch2/catch.hpp>

using sb::model::DenoiserConfig;

TEST_CASE("config: presets have the documented sizes", "[model]") {
    auto tiny = sb::model::preset_config("tiny", 40, 3);
    REQUIRE(tiny.ok());
    CHECK(tiny->d_model == 64);
    CHECK(tiny->ff_dim == 256);
    CHECK(tiny->layers == 2);
    CHECK(tiny->heads == 4);
    CHECK(tiny->cond_layers == 1);
    CHECK(tiny->frames == 60);
    auto paper = sb::model::preset_config("paper", 40, 3);
    REQUIRE(paper.ok());
    CHECK(paper->d_model == 512);
    CHECK(paper->layers == 8);
    CHECK(paper->cond_layers == 2);
    auto unknown = sb::model::preset_config("huge", 40, 3);
    REQUIRE_FALSE(unknown.ok());
    CHECK_THAT(unknown.status().message(), Catch::Contains("tiny, small or paper"));
    CHECK_FALSE(sb::model::preset_config("small", 0, 3).ok());
}

TEST_CASE("config: JSON round trip is exact", "[model]") {
    auto small = sb::model::preset_config("small", 137, 3);
    REQUIRE(small.ok());
    auto text = sb::json::dump(sb::model::to_json(*small));
    auto parsed = sb::json::parse(text);
    REQUIRE(parsed.ok());
    auto back = sb::model::denoiser_config_from_json(*parsed);
    REQUIRE(back.ok());
    CHECK(*back == *small);
}

TEST_CASE("config: JSON with unknown, missing, mistyped or unbounded fields is refused",
          "[model]") {
    auto small = sb::model::preset_config("small", 137, 3);
    REQUIRE(small.ok());
    auto mutate = [&](auto&& change) {
        sb::json::Value v = sb::model::to_json(*small);
        change(v.as_object());
        auto result = sb::model::denoiser_config_from_json(v);
        REQUIRE_FALSE(result.ok());
        return result.status().message();
    };
    CHECK_THAT(mutate([](auto& o) { o["note"] = "hi"; }),
               Catch::Contains("unexpected field 'note'"));
    CHECK_THAT(mutate([](auto& o) { o.erase("layers"); }),
               Catch::Contains("missing field 'layers'"));
    CHECK_THAT(mutate([](auto& o) { o["heads"] = "4"; }), Catch::Contains("'heads' must be"));
    CHECK_THAT(mutate([](auto& o) { o["d_model"] = 1 << 20; }), Catch::Contains("d_model"));
    CHECK_THAT(mutate([](auto& o) { o["layers"] = 0; }), Catch::Contains("layers"));
    CHECK_THAT(mutate([](auto& o) { o["heads"] = 3; }), Catch::Contains("heads"));
    CHECK_THAT(mutate([](auto& o) { o["dropout"] = 1.5; }), Catch::Contains("dropout"));
    CHECK_THAT(mutate([](auto& o) { o["frames"] = -5; }), Catch::Contains("frames"));
    CHECK_THAT(mutate([](auto& o) {
                   o["d_model"] = 2048, o["ff_dim"] = 8192, o["layers"] = 32, o["heads"] = 8;
               }),
               Catch::Contains("parameters exceed"));
    CHECK_FALSE(sb::model::denoiser_config_from_json(sb::json::Value(3)).ok());
}

TEST_CASE("config: expected tensors name every weight with its shape", "[model]") {
    auto tiny = sb::model::preset_config("tiny", 40, 3);
    REQUIRE(tiny.ok());
    auto tensors = sb::model::expected_tensors(*tiny);
    CHECK(tensors.at("input_projection.weight") == std::vector<int64_t>{64, 40});
    CHECK(tensors.at("output_projection.bias") == std::vector<int64_t>{40});
    CHECK(tensors.at("null_cond_tokens") == std::vector<int64_t>{1, 60, 64});
    CHECK(tensors.at("decoder.1.cross_attn.kv.weight") == std::vector<int64_t>{128, 64});
    CHECK(tensors.count("decoder.2.norm1.weight") == 0);
    CHECK(tensors.count("cond_encoder.0.ff.linear1.weight") == 1);
}
