// The publish policy through a real coordinator on 127.0.0.1: what max_epsilon and require_dp
// refuse (reason in the reply and in the audit log, nothing stored), what they accept, and the
// epsilon `audit report` lists for each accepted bundle.
#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/net/uploader.h"
#include "common/privacy/rdp.h"
#include "common/util/fs.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/store/audit_report.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/store.h"
#include "tests/common/bundle/bundle_fixtures.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/signed_bundles.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

// A random model of `style` signed by `peer`; `privacy` (if any) goes into its manifest.
test::SignedBundle make_bundle(const test::TempDir& dir, const test::Peer& peer,
                               const std::string& style, uint64_t seed,
                               const std::optional<model::PrivacyRecord>& privacy) {
    return test::make_signed_bundle(dir, peer, style, seed,
                                    [&](model::Manifest& m) { m.privacy = privacy; });
}

// A record whose epsilon is what its parameters give (or `claimed`, to understate it), with the
// statistics' two releases at sigma 4 as train writes them (or without: statistics not covered).
model::PrivacyRecord record(double sigma, int64_t steps, std::optional<double> claimed = {},
                            bool statistics = true) {
    model::PrivacyRecord r;
    r.unit = "file";
    r.sample_rate = 0.05;
    r.noise_multiplier = sigma;
    r.clip_norm = 1.0;
    r.steps = steps;
    r.delta = 1e-5;
    std::vector<privacy::AccountedPhase> phases = {{r.sample_rate, sigma, steps}};
    if (statistics) {
        model::StatisticsPrivacyRecord released;
        released.noise_multiplier = 4;
        released.mean_clip = 2;
        released.spread_clip = 0.5;
        r.statistics = released;
        phases.push_back({1.0, 4.0, 2});
    }
    r.epsilon = claimed ? *claimed : privacy::epsilon_for(phases, r.delta);
    return r;
}

std::vector<audit::Record> records(const test::ServerFixture& server) {
    auto report = audit::verify_log(coord::StorePaths{server.store()}.audit_log(), true);
    REQUIRE(report.ok());
    REQUIRE(report->ok);
    return report->parsed;
}

size_t model_count(const test::ServerFixture& server) {
    auto entries = coord::Registry(coord::StorePaths{server.store()}.models()).scan();
    REQUIRE(entries.ok());
    return entries->size();
}

void require_refused(test::ServerFixture& server, const Result<net::UploadResult>& result,
                     const std::string& reason, size_t models_before) {
    REQUIRE_FALSE(result.ok());
    CHECK_THAT(result.status().message(), Catch::Contains(reason));
    bool logged = false;
    for (const auto& r : records(server)) {
        logged |= r.entry.decision == "refused" && r.entry.reason.find(reason) != std::string::npos;
    }
    CHECK(logged);
    CHECK(model_count(server) == models_before);
}

}  // namespace

TEST_CASE("publish policy: bundles above max_epsilon or without DP are refused and logged",
          "[coordinator][privacy]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    coord::PublishPolicy policy;
    policy.max_epsilon = 5;
    server.start(coord::make_bundle_validator(policy));

    const model::PrivacyRecord within = record(/*sigma=*/1.5, /*steps=*/200);
    const model::PrivacyRecord above = record(/*sigma=*/0.8, /*steps=*/2000);
    REQUIRE(within.epsilon < 5);
    REQUIRE(above.epsilon > 5);

    require_refused(
        server,
        test::publish_bundle(server, site, make_bundle(dir, site, "stomp", 1, std::nullopt)),
        "no differential-privacy record", 0);
    require_refused(server,
                    test::publish_bundle(server, site, make_bundle(dir, site, "stomp", 2, above)),
                    "exceeds this coordinator's max_epsilon 5", 0);
    // A record that understates its epsilon is refused for it.
    require_refused(server,
                    test::publish_bundle(
                        server, site, make_bundle(dir, site, "stomp", 3, record(0.8, 2000, 1.0))),
                    "understates its epsilon", 0);

    auto accepted = test::publish_bundle(server, site, make_bundle(dir, site, "stomp", 4, within));
    INFO((accepted.ok() ? "" : accepted.status().message()));
    REQUIRE(accepted.ok());
    CHECK(model_count(server) == 1);

    // audit report lists the accepted bundle's epsilon.
    json::Value report = coord::audit_report(records(server));
    const json::Array& list = report.as_object()
                                  .at("sites")
                                  .as_object()
                                  .at("clinic-a")
                                  .as_object()
                                  .at("accepted")
                                  .as_array();
    REQUIRE(list.size() == 1);
    const std::string listed = list[0].as_object().at("dp_epsilon").as_string();
    char expected[32];
    std::snprintf(expected, sizeof(expected), "%.4g per file", within.epsilon);
    CHECK_THAT(listed, Catch::StartsWith(expected));
}

TEST_CASE("publish policy: require_dp refuses a bundle without DP and accepts one with it",
          "[coordinator][privacy]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-b", coord::Role::kSite);
    coord::PublishPolicy policy;
    policy.require_dp = true;
    server.start(coord::make_bundle_validator(policy));
    require_refused(
        server, test::publish_bundle(server, site, make_bundle(dir, site, "sway", 1, std::nullopt)),
        "requires DP", 0);
    REQUIRE(test::publish_bundle(server, site, make_bundle(dir, site, "sway", 2, record(0.8, 2000)))
                .ok());
    CHECK(model_count(server) == 1);
}

TEST_CASE("publish policy: coordinator.json keeps max_epsilon and require_dp from init",
          "[coordinator][privacy]") {
    test::TempDir dir;
    coord::StoreConfig config;
    config.publish.max_epsilon = 8;
    config.publish.require_dp = true;
    REQUIRE(coord::init_store(dir / "store", config).ok());
    auto read = coord::read_config(coord::StorePaths{dir / "store"});
    REQUIRE(read.ok());
    CHECK(read->publish.max_epsilon == 8);
    CHECK(read->publish.require_dp);
    config.publish.max_epsilon = -1;
    CHECK_FALSE(coord::init_store(dir / "other", config).ok());
}

namespace {

// A passing audit summary of the manifest's weights, as `publish --audit` attaches it.
void attach_passing_audit(model::Manifest& m) {
    model::AuditRecord a;
    a.verdict = "pass";
    a.weights_sha256 = m.weights_sha256;
    a.seed = 3;
    a.samples = 16;
    a.training_clips = 40;
    a.training_files = 4;
    a.holdout_clips = 30;
    a.holdout_files = 3;
    a.median_training_cm = 9.5;
    a.median_holdout_cm = 9.7;
    a.nn_threshold = 0.4;
    a.nn_flagged = 0;
    a.auc = 0.52;
    a.auc_low = 0.41;
    a.auc_high = 0.63;
    a.tpr = 0.02;
    a.tpr_high = 0.08;
    a.max_auc = 0.6;
    a.max_tpr = 0.1;
    a.max_flagged_share = 0.05;
    REQUIRE(model::audit_verdict(a) == "pass");
    m.audit = a;
    m.format_version = model::kManifestFormatVersion;
}

}  // namespace

TEST_CASE("publish policy: require_audit refuses a bundle without a passing audit summary",
          "[coordinator][privacy]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-b", coord::Role::kSite);
    coord::PublishPolicy policy;
    policy.require_audit = true;
    server.start(coord::make_bundle_validator(policy));

    require_refused(
        server, test::publish_bundle(server, site, make_bundle(dir, site, "sway", 1, std::nullopt)),
        "no signed audit summary and this coordinator requires a passing one", 0);

    const model::PrivacyRecord dp = record(/*sigma=*/1.5, /*steps=*/200);
    auto audited = test::make_signed_bundle(dir, site, "sway", 2, [&](model::Manifest& m) {
        m.privacy = dp;
        attach_passing_audit(m);
    });
    auto accepted = test::publish_bundle(server, site, audited);
    INFO((accepted.ok() ? "" : accepted.status().message()));
    REQUIRE(accepted.ok());
    CHECK(model_count(server) == 1);

    // audit report: the accepted bundle's audit verdict beside its epsilon.
    json::Value report = coord::audit_report(records(server));
    const json::Object& clinic =
        report.as_object().at("sites").as_object().at("clinic-b").as_object();
    const json::Array& list = clinic.at("accepted").as_array();
    REQUIRE(list.size() == 1);
    CHECK_THAT(list[0].as_object().at("audit").as_string(),
               Catch::StartsWith("pass (AUC 0.52, TPR 0.02 at FPR 0.01, 0/16 flagged)"));
    char expected[32];
    std::snprintf(expected, sizeof(expected), "%.4g per file", dp.epsilon);
    CHECK_THAT(list[0].as_object().at("dp_epsilon").as_string(), Catch::StartsWith(expected));
    CHECK(clinic.at("refused").as_array().size() == 1);
    const std::string text = coord::audit_report_text(report);
    CHECK_THAT(text, Catch::Contains("audit pass (AUC 0.52"));
}

TEST_CASE("publish policy: the statistics' releases count in the recomputed epsilon",
          "[coordinator][privacy]") {
    model::PrivacyRecord r = record(/*sigma=*/1.5, /*steps=*/200, std::nullopt, false);
    const double steps_only = coord::recomputed_epsilon(r);
    model::StatisticsPrivacyRecord statistics;
    statistics.noise_multiplier = 4;
    statistics.mean_clip = 2;
    statistics.spread_clip = 0.5;
    r.statistics = statistics;
    const double with_statistics = coord::recomputed_epsilon(r);
    CHECK(with_statistics > steps_only);
    CHECK(with_statistics ==
          Approx(privacy::epsilon_for({{0.05, 1.5, 200}, {1.0, 4.0, 2}}, r.delta)));

    // A record that claims the steps' epsilon alone understates it: refused whatever the limit.
    r.epsilon = steps_only;
    coord::PublishPolicy policy;
    policy.max_epsilon = with_statistics * 1.01;
    model::Manifest m;
    m.privacy = r;
    const Status refused = coord::check_publish_policy(policy, m);
    CHECK(refused.code() == StatusCode::kPermissionDenied);
    CHECK_THAT(refused.message(), Catch::Contains("understates its epsilon"));
    m.privacy->epsilon = with_statistics;
    CHECK(coord::check_publish_policy(policy, m).ok());
    policy.max_epsilon = (steps_only + with_statistics) / 2;
    CHECK_THAT(coord::check_publish_policy(policy, m).message(),
               Catch::Contains("exceeds this coordinator's max_epsilon"));
}

TEST_CASE(
    "publish policy: require_dp alone refuses an understated epsilon and uncovered "
    "statistics",
    "[coordinator][privacy]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-c", coord::Role::kSite);
    coord::PublishPolicy policy;
    policy.require_dp = true;
    server.start(coord::make_bundle_validator(policy));

    const model::PrivacyRecord honest = record(/*sigma=*/0.8, /*steps=*/2000);
    REQUIRE(honest.epsilon > 5);
    require_refused(
        server,
        test::publish_bundle(server, site,
                             make_bundle(dir, site, "lilt", 1, record(0.8, 2000, /*claimed=*/1.0))),
        "the bundle's privacy record understates its epsilon: it says 1 per file", 0);
    require_refused(
        server,
        test::publish_bundle(server, site,
                             make_bundle(dir, site, "lilt", 2,
                                         record(0.8, 2000, std::nullopt, /*statistics=*/false))),
        "standardization statistics are not covered by its differential-privacy record", 0);
    // Within the tolerance of another accountant's rounding, and above: accepted.
    auto rounded = honest;
    rounded.epsilon = honest.epsilon * (1 - coord::kEpsilonTolerance / 2);
    REQUIRE(test::publish_bundle(server, site, make_bundle(dir, site, "lilt", 3, rounded)).ok());
    CHECK(model_count(server) == 1);
}

TEST_CASE("publish policy: an adapter's record needs no statistics, its base's are public",
          "[coordinator][privacy]") {
    coord::PublishPolicy policy;
    policy.require_dp = true;
    model::Manifest m;
    m.privacy = record(0.8, 2000, std::nullopt, /*statistics=*/false);
    m.kind = model::ModelKind::kStyle;
    CHECK_THAT(coord::check_publish_policy(policy, m).message(),
               Catch::Contains("statistics are not covered"));
    CHECK_THAT(coord::describe_privacy(m), Catch::EndsWith("statistics not covered"));
    m.kind = model::ModelKind::kAdapter;
    CHECK(coord::check_publish_policy(policy, m).ok());
    CHECK_THAT(coord::describe_privacy(m), Catch::EndsWith("per file (delta 1e-05)"));
    // The epsilon rules still hold for it.
    m.privacy->epsilon = 1.0;
    CHECK_THAT(coord::check_publish_policy(policy, m).message(),
               Catch::Contains("understates its epsilon"));
}

TEST_CASE(
    "publish policy: without a DP requirement a record is accepted and listed with the "
    "larger epsilon",
    "[coordinator][privacy]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-d", coord::Role::kSite);
    server.start(coord::make_bundle_validator(coord::PublishPolicy{}));
    const model::PrivacyRecord honest = record(/*sigma=*/0.8, /*steps=*/2000);
    REQUIRE(
        test::publish_bundle(server, site, make_bundle(dir, site, "hop", 1, record(0.8, 2000, 1.0)))
            .ok());
    REQUIRE(
        test::publish_bundle(
            server, site, make_bundle(dir, site, "hop", 2, record(0.8, 2000, std::nullopt, false)))
            .ok());
    json::Value report = coord::audit_report(records(server));
    const json::Array& list = report.as_object()
                                  .at("sites")
                                  .as_object()
                                  .at("clinic-d")
                                  .as_object()
                                  .at("accepted")
                                  .as_array();
    REQUIRE(list.size() == 2);
    // The understated record is listed with what its parameters give, not its claim.
    char expected[32];
    std::snprintf(expected, sizeof(expected), "%.4g per file", honest.epsilon);
    CHECK_THAT(list[0].as_object().at("dp_epsilon").as_string(), Catch::StartsWith(expected));
    CHECK_THAT(list[1].as_object().at("dp_epsilon").as_string(),
               Catch::EndsWith("statistics not covered"));
}
