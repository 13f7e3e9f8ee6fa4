#include "common/model/manifest.h"

#include <catch2/catch.hpp>

#include "tests/common/model/model_fixtures.h"

using sb::model::Manifest;

namespace {

// Serializes, edits the JSON, and returns the reader's error.
template <typename Edit>
std::string refusal(Edit edit) {
    sb::json::Value v = sb::model::to_json(sb::test::legged_manifest());
    edit(v.as_object());
    auto parsed = sb::model::parse_manifest(sb::json::dump(v));
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == sb::StatusCode::kInvalidArgument);
    return parsed.status().message();
}

}  // namespace

TEST_CASE("manifest: round trip is exact, with and without the publish fields", "[model]") {
    Manifest m = sb::test::legged_manifest();
    REQUIRE(sb::model::validate(m).ok());
    auto back = sb::model::parse_manifest(sb::model::serialize_manifest(m));
    REQUIRE(back.ok());
    CHECK(*back == m);
    CHECK_FALSE(back->site.has_value());

    m.site = "clinic-7";
    m.published_at = 1'765'500'000'000;
    auto published = sb::model::parse_manifest(sb::model::serialize_manifest(m));
    REQUIRE(published.ok());
    CHECK(*published == m);
    // Deterministic bytes.
    CHECK(sb::model::serialize_manifest(*published) == sb::model::serialize_manifest(m));
}

TEST_CASE("manifest: the strict reader refuses anything outside the format", "[model]") {
    using sb::json::Object;
    CHECK_THAT(refusal([](Object& o) { o["notes"] = "raw motion here"; }),
               Catch::Contains("unexpected field 'notes'"));
    CHECK_THAT(refusal([](Object& o) { o.erase("weights_sha256"); }),
               Catch::Contains("weights_sha256"));
    CHECK_THAT(refusal([](Object& o) { o["format_version"] = 5; }),
               Catch::Contains("format_version 5"));
    CHECK_THAT(refusal([](Object& o) { o["style"] = "../etc"; }), Catch::Contains("style name"));
    CHECK_THAT(refusal([](Object& o) { o["style"] = "Walk"; }), Catch::Contains("style name"));
    CHECK_THAT(refusal([](Object& o) { o["style"] = std::string(65, 'a'); }),
               Catch::Contains("style"));
    CHECK_THAT(refusal([](Object& o) { o["site"] = ""; }), Catch::Contains("site name"));
    CHECK_THAT(refusal([](Object& o) { o["site"] = 5; }), Catch::Contains("'site' must be"));
    CHECK_THAT(refusal([](Object& o) { o["published_at"] = -1; }), Catch::Contains("published_at"));
    CHECK_THAT(refusal([](Object& o) { o["weights_sha256"] = std::string(64, 'G'); }),
               Catch::Contains("hex"));
    CHECK_THAT(refusal([](Object& o) { o["architecture"]["layers"] = 1000; }),
               Catch::Contains("layers"));
    CHECK_THAT(refusal([](Object& o) { o["architecture"]["feature_dim"] = 12; }),
               Catch::Contains("layout has F"));
    Manifest longer = sb::test::legged_manifest();
    longer.standardization.feature_mean.push_back(0.5f);
    longer.standardization.feature_std.push_back(0.5f);
    auto longer_parsed = sb::model::parse_manifest(sb::json::dump(sb::model::to_json(longer)));
    REQUIRE_FALSE(longer_parsed.ok());
    CHECK_THAT(longer_parsed.status().message(), Catch::Contains("the layout needs"));
    CHECK_THAT(refusal([](Object& o) { o["training"]["final_loss"] = -3.0; }),
               Catch::Contains("final_loss"));
    CHECK_THAT(refusal([](Object& o) { o["training"]["preset"] = "huge"; }),
               Catch::Contains("preset"));
    CHECK_THAT(refusal([](Object& o) { o["training"]["clips_data"] = sb::json::Array{}; }),
               Catch::Contains("unexpected field"));
    CHECK_THAT(refusal([](Object& o) { o["layout"]["fps"] = "thirty"; }),
               Catch::Contains("layout"));

    CHECK_FALSE(sb::model::parse_manifest("[]").ok());
    CHECK_FALSE(sb::model::parse_manifest("{\"style\": \"a\", \"style\": \"b\"}").ok());
    CHECK_FALSE(sb::model::parse_manifest(std::string(sb::model::kMaxManifestBytes + 1, ' ')).ok());
}

TEST_CASE("manifest: weights are checked against the architecture by name, dtype and shape",
          "[model]") {
    Manifest m = sb::test::legged_manifest();
    const auto expected = sb::model::expected_tensors(m.architecture);
    auto header_of = [](const std::map<std::string, std::vector<int64_t>>& shapes,
                        sb::bundle::DType dtype = sb::bundle::DType::kF32) {
        sb::bundle::SafetensorsHeader h;
        uint64_t position = 0;
        for (const auto& [name, shape] : shapes) {
            uint64_t n = 4;
            for (int64_t s : shape) n *= static_cast<uint64_t>(s);
            h.tensors.push_back({name, dtype, shape, position, position + n});
            position += n;
        }
        return h;
    };
    CHECK(sb::model::check_weights(header_of(expected), m.architecture).ok());

    auto extra = expected;
    extra["stolen.motion"] = {150, 40};
    CHECK_THAT(sb::model::check_weights(header_of(extra), m.architecture).message(),
               Catch::Contains("unexpected tensor 'stolen.motion'"));
    auto missing = expected;
    missing.erase("decoder.1.film3.bias");
    CHECK_THAT(sb::model::check_weights(header_of(missing), m.architecture).message(),
               Catch::Contains("missing tensor 'decoder.1.film3.bias'"));
    auto reshaped = expected;
    reshaped["null_cond_tokens"] = {1, 150, 64};
    CHECK_THAT(sb::model::check_weights(header_of(reshaped), m.architecture).message(),
               Catch::Contains("'null_cond_tokens' has shape [1, 150, 64]"));
    CHECK_THAT(
        sb::model::check_weights(header_of(expected, sb::bundle::DType::kF64), m.architecture)
            .message(),
        Catch::Contains("expected F32"));
}

namespace {

sb::model::PrivacyRecord dp_record() {
    sb::model::PrivacyRecord r;
    r.unit = "file";
    r.sample_rate = 0.25;
    r.noise_multiplier = 1.3;
    r.clip_norm = 1.0;
    r.steps = 800;
    r.noise_draws = 2;
    r.epsilon = 9.5;
    r.delta = 1e-5;
    return r;
}

// A passing audit of the legged manifest's weights.
sb::model::AuditRecord audit_record(const Manifest& m) {
    sb::model::AuditRecord r;
    r.weights_sha256 = m.weights_sha256;
    r.seed = 3;
    r.samples = 64;
    r.training_clips = 690;
    r.training_files = 49;
    r.holdout_clips = 170;
    r.holdout_files = 12;
    r.median_training_cm = 7.25;
    r.median_holdout_cm = 7.5;
    r.nn_threshold = 0.41;
    r.nn_flagged = 3;
    r.auc = 0.55;
    r.auc_low = 0.49;
    r.auc_high = 0.61;
    r.tpr = 0.02;
    r.tpr_low = 0.0;
    r.tpr_high = 0.05;
    r.max_auc = 0.6;
    r.max_tpr = 0.1;
    r.max_flagged_share = 0.05;
    r.verdict = "pass";
    return r;
}

}  // namespace

TEST_CASE(
    "manifest: an audit record round-trips in version 3, and a version-2 manifest loads "
    "without one",
    "[model]") {
    Manifest m = sb::test::legged_manifest();
    CHECK(m.format_version == 2);  // without an audit, readable by version-2 coordinators
    m.audit = audit_record(m);
    CHECK_FALSE(sb::model::validate(m).ok());
    m.format_version = sb::model::kManifestFormatVersion;
    REQUIRE(sb::model::validate(m).ok());
    auto back = sb::model::parse_manifest(sb::model::serialize_manifest(m));
    REQUIRE(back.ok());
    CHECK(*back == m);
    REQUIRE(back->audit.has_value());
    CHECK(back->audit->auc == 0.55);

    sb::json::Value old = sb::model::to_json(sb::test::legged_manifest());
    old.as_object()["format_version"] = 2;
    old.as_object()["privacy"] = sb::model::to_json(dp_record());
    auto legacy = sb::model::parse_manifest(sb::json::dump(old));
    REQUIRE(legacy.ok());
    CHECK(legacy->format_version == 2);
    CHECK_FALSE(legacy->audit.has_value());
    CHECK(legacy->privacy.has_value());
}

TEST_CASE(
    "manifest: an audit record of other weights, in an old version, or whose verdict its "
    "numbers contradict is refused",
    "[model]") {
    using sb::json::Object;
    const Manifest base = sb::test::legged_manifest();
    auto with_record = [&](auto edit) {
        return refusal([&](Object& o) {
            o["format_version"] = 3;
            o["audit"] = sb::model::to_json(audit_record(base));
            edit(o);
        });
    };
    CHECK_THAT(with_record([](Object& o) { o["format_version"] = 2; }),
               Catch::Contains("format_version 3"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["weights_sha256"] = std::string(64, 'a'); }),
               Catch::Contains("other weights"));
    // A site that writes "pass" beside an AUC over its own threshold.
    CHECK_THAT(with_record([](Object& o) { o["audit"]["auc"] = 0.9; }),
               Catch::Contains("contradicts"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["nn_flagged"] = 10; }),
               Catch::Contains("contradicts"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["nn_flagged"] = 65; }),
               Catch::Contains("audit.nn_flagged"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["verdict"] = "maybe"; }),
               Catch::Contains("audit.verdict"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["auc_low"] = 0.7; }),
               Catch::Contains("reversed"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["tpr"] = 1.5; }),
               Catch::Contains("audit.tpr"));
    CHECK_THAT(with_record([](Object& o) { o["audit"]["clip"] = "x"; }), Catch::Contains("clip"));
    CHECK_THAT(with_record([](Object& o) { o["audit"].as_object().erase("auc"); }),
               Catch::Contains("auc"));
    // An honest failure is a valid record (its verdict follows from its numbers).
    auto failed = audit_record(base);
    failed.auc = 0.9;
    failed.verdict = "fail";
    CHECK(sb::model::validate(failed).ok());
    CHECK(sb::model::audit_verdict(failed) == "fail");
}

TEST_CASE("manifest: the DP record round-trips, and an old version-1 manifest loads as no DP",
          "[model]") {
    Manifest m = sb::test::legged_manifest();
    m.privacy = dp_record();
    auto back = sb::model::parse_manifest(sb::model::serialize_manifest(m));
    REQUIRE(back.ok());
    CHECK(*back == m);
    REQUIRE(back->privacy.has_value());
    CHECK(back->privacy->epsilon == 9.5);

    // A version-1 manifest, as bundles published before the DP record were written.
    sb::json::Value old = sb::model::to_json(sb::test::legged_manifest());
    old.as_object()["format_version"] = 1;
    auto legacy = sb::model::parse_manifest(sb::json::dump(old));
    REQUIRE(legacy.ok());
    CHECK(legacy->format_version == 1);
    CHECK_FALSE(legacy->privacy.has_value());
}

TEST_CASE("manifest: a DP record outside its format is refused with the field named", "[model]") {
    using sb::json::Object;
    auto with_record = [](auto edit) {
        return refusal([&](Object& o) {
            o["privacy"] = sb::model::to_json(dp_record());
            edit(o);
        });
    };
    CHECK_THAT(with_record([](Object& o) { o["format_version"] = 1; }),
               Catch::Contains("format_version 2"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"]["unit"] = "patient"; }),
               Catch::Contains("privacy.unit"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"]["epsilon"] = -1.0; }),
               Catch::Contains("privacy.epsilon"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"]["delta"] = 0.0; }),
               Catch::Contains("privacy.delta"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"]["sample_rate"] = 1.5; }),
               Catch::Contains("privacy.sample_rate"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"]["notes"] = "x"; }),
               Catch::Contains("notes"));
    CHECK_THAT(with_record([](Object& o) { o["privacy"].as_object().erase("noise_multiplier"); }),
               Catch::Contains("noise_multiplier"));
}
