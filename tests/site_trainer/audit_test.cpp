// site_trainer audit: the library on tiny models trained by the real executable on clips of the
// synthetic generator, the command's exit codes, and the summary publish attaches.
#include "site_trainer/audit.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "common/bundle/bundle_check.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/dp_statistics.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

void synthesize(const TempDir& dir, const std::string& name, int files, int first_index) {
    auto result = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                         (dir / name).string(), "--style", "tired", "--clips",
                                         std::to_string(files), "--seed", "3", "--frames", "150",
                                         "--first-index", std::to_string(first_index)});
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
}

void train(const TempDir& dir, const std::string& data, const std::string& out,
           std::vector<std::string> extra) {
    std::vector<std::string> argv = {sb::test::executable("site_trainer").string(),
                                     "train",
                                     "--data",
                                     (dir / data).string(),
                                     "--style",
                                     "tired",
                                     "--out",
                                     (dir / out).string(),
                                     "--preset",
                                     "tiny",
                                     "--seed",
                                     "1"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    auto result = sb::test::run_process(argv);
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
}

sb::site::AuditOptions quick_options(const TempDir& dir, const std::string& model,
                                     const std::string& data, const std::string& holdout) {
    sb::site::AuditOptions options;
    options.model_dir = dir / model;
    options.training_dir = dir / data;
    options.holdout_dir = dir / holdout;
    options.samples = 16;
    options.ddim_steps = 20;
    options.bootstrap = 200;
    return options;
}

}  // namespace

TEST_CASE("audit: a model trained to memorize two files fails, a DP-SGD model passes",
          "[site][audit][privacy]") {
    TempDir dir;
    // 24 files of one style, each with its own random variation of it: the even ones are the DP
    // model's data (12 units), the odd ones are held out, and the memorizer sees two even files
    // many times over.
    synthesize(dir, "all", 24, 0);
    for (const char* side : {"even", "odd", "two"}) {
        std::filesystem::create_directories(dir / side);
    }
    for (int i = 0; i < 24; ++i) {
        char name[32];
        std::snprintf(name, sizeof(name), "tired_%03d.bvh", i);
        if (i == 0 || i == 2) std::filesystem::copy_file(dir / "all" / name, dir / "two" / name);
        std::filesystem::rename(dir / "all" / name, dir / (i % 2 == 0 ? "even" : "odd") / name);
    }
    train(dir, "two", "memorizer", {"--steps", "300", "--batch", "8"});
    // The DP noise comes from the secret seed train keeps in MODEL_DIR/dp-noise.seed, drawn from
    // std::random_device when the file is absent: every run of the test would train another DP
    // model, and 12 against 12 files leave the AUC's sampling spread wide enough that some of
    // them fail. Written beforehand, the seed makes this DP model, and the test, repeatable.
    REQUIRE(sb::util::ensure_directory(dir / "dp").ok());
    REQUIRE(sb::util::write_file_atomic(dir / "dp" / sb::site::kNoiseSeedFileName, "1\n",
                                        sb::util::FileAccess::kOwnerOnly)
                .ok());
    train(dir, "even", "dp",
          {"--steps", "200", "--batch", "4", "--dp-unit", "file", "--dp-epsilon", "1", "--dp-delta",
           "1e-3", "--dp-stats-noise", "20"});

    {
        // Scoped: a failure below must print the DP model's report, not this one too.
        auto memorizer = sb::site::run_audit(quick_options(dir, "memorizer", "two", "odd"));
        REQUIRE(memorizer.ok());
        INFO(sb::site::format_audit_report(*memorizer));
        CHECK(memorizer->record.verdict == "fail");
        CHECK(memorizer->membership.auc > 0.95);
        CHECK(memorizer->membership.tpr > 0.5);
        // Near-copies: chance flags 1 % of samples (the held-out calibration); >= 3 of 16 alone
        // fails the verdict's 5 %.
        CHECK(memorizer->record.nn_flagged >= 3);
        CHECK(memorizer->closer_to_training_share > 0.9);
        CHECK(memorizer->record.median_training_cm < memorizer->record.median_holdout_cm);
        CHECK(memorizer->training_files == 2);
        CHECK(memorizer->holdout_files == 12);
        CHECK(memorizer->body_parts.size() >= 5);  // legs, arms, spine (and head)
    }

    auto dp = sb::site::run_audit(quick_options(dir, "dp", "even", "odd"));
    REQUIRE(dp.ok());
    INFO(sb::site::format_audit_report(*dp));
    CHECK(dp->record.verdict == "pass");
    CHECK(dp->failures.empty());
    REQUIRE(dp->privacy.has_value());
    CHECK(dp->membership.auc <= 0.6);
    CHECK(dp->record.nn_flagged <= 1);

    // The same audit twice: the same numbers (every random choice is seeded).
    auto again = sb::site::run_audit(quick_options(dir, "dp", "even", "odd"));
    REQUIRE(again.ok());
    CHECK(again->record == dp->record);

    // The command: a failed verdict is exit 1 and still prints the report and writes the summary.
    const std::string site_trainer = sb::test::executable("site_trainer").string();
    auto command = sb::test::run_process(
        {site_trainer, "audit", "--model", (dir / "memorizer").string(), "--data",
         (dir / "two").string(), "--holdout", (dir / "odd").string(), "--samples", "8",
         "--ddim-steps", "10", "--bootstrap", "100", "--json", "--out",
         (dir / "memorizer-audit.json").string()});
    CHECK(command.exit_code == 1);
    CHECK_THAT(command.err, Catch::Contains("failed: membership AUC"));
    auto report = sb::json::parse(command.out);
    REQUIRE(report.ok());
    CHECK(report->find("verdict")->as_string() == "fail");
    auto failed_summary = sb::util::read_file(dir / "memorizer-audit.json", 1 << 16);
    REQUIRE(failed_summary.ok());

    // publish --audit: a passed summary of these weights goes into the signed manifest.
    auto dp_manifest = sb::util::read_file(dir / "dp" / "manifest.json", 1 << 20);
    auto dp_weights = sb::util::read_file(dir / "dp" / "weights.safetensors", 1 << 30);
    REQUIRE(dp_manifest.ok());
    REQUIRE(dp_weights.ok());
    const std::string dp_summary = sb::json::dump(sb::model::to_json(dp->record));
    auto attached = sb::site::attach_audit_summary(*dp_manifest, dp_summary);
    REQUIRE(attached.ok());
    auto keys = sb::bundle::ed25519_generate();
    REQUIRE(keys.ok());
    auto bundle = sb::bundle::sign_bundle(*attached, *dp_weights, keys->secret, keys->public_key,
                                          "clinic-a", 1700000000000);
    REQUIRE(bundle.ok());
    auto checked = sb::bundle::check_bundle(bundle->manifest, bundle->signature, bundle->weights,
                                            keys->public_key, "clinic-a");
    REQUIRE(checked.ok());
    REQUIRE(checked->manifest.audit.has_value());
    CHECK(*checked->manifest.audit == dp->record);
    // Without --audit the bundle still carries no audit and is still accepted.
    auto plain = sb::bundle::sign_bundle(*dp_manifest, *dp_weights, keys->secret, keys->public_key,
                                         "clinic-a", 1700000000000);
    REQUIRE(plain.ok());
    CHECK_FALSE(plain->manifest.find("\"audit\"") != std::string::npos);

    auto failing = sb::site::attach_audit_summary(
        *sb::util::read_file(dir / "memorizer" / "manifest.json", 1 << 20), *failed_summary);
    REQUIRE_FALSE(failing.ok());
    CHECK_THAT(failing.status().message(), Catch::Contains("audit failed"));
    auto other = sb::site::attach_audit_summary(*dp_manifest, *failed_summary);
    REQUIRE_FALSE(other.ok());
    CHECK_THAT(other.status().message(), Catch::Contains("other weights"));
}

TEST_CASE("audit: mismatched or hostile inputs are refused with the reason", "[site][audit]") {
    TempDir dir;
    synthesize(dir, "train", 2, 0);
    synthesize(dir, "other", 2, 10);
    synthesize(dir, "one", 1, 20);
    train(dir, "train", "model", {"--steps", "2", "--batch", "4"});

    auto refusal = [&](const std::string& data, const std::string& holdout) {
        auto report = sb::site::run_audit(quick_options(dir, "model", data, holdout));
        REQUIRE_FALSE(report.ok());
        return report.status().message();
    };
    // The training data as its own held-out set would make any model look private.
    CHECK_THAT(refusal("train", "train"), Catch::Contains("is also a training clip"));
    CHECK_THAT(refusal("other", "train"), Catch::Contains("not the data the model was trained on"));
    CHECK_THAT(refusal("train", "one"), Catch::Contains("at least 2 files"));
    CHECK_THAT(refusal("train", "missing"), Catch::Contains("missing"));
    auto no_model = sb::site::run_audit(quick_options(dir, "nothing", "train", "other"));
    REQUIRE_FALSE(no_model.ok());
    CHECK_THAT(no_model.status().message(), Catch::Contains("nothing"));

    auto options = quick_options(dir, "model", "train", "other");
    options.loss_times = {1000};
    CHECK_FALSE(sb::site::run_audit(options).ok());

    const std::string site_trainer = sb::test::executable("site_trainer").string();
    const std::vector<std::string> base = {site_trainer, "audit",
                                           "--model",    (dir / "model").string(),
                                           "--data",     (dir / "train").string(),
                                           "--holdout",  (dir / "other").string()};
    auto with = [&](std::vector<std::string> extra) {
        std::vector<std::string> argv = base;
        argv.insert(argv.end(), extra.begin(), extra.end());
        return sb::test::run_process(argv);
    };
    auto bad_auc = with({"--max-auc", "2"});
    CHECK(bad_auc.exit_code == 2);
    CHECK_THAT(bad_auc.err, Catch::Contains("--max-auc"));
    auto bad_times = with({"--loss-times", "20,x"});
    CHECK(bad_times.exit_code == 2);
    CHECK_THAT(bad_times.err, Catch::Contains("--loss-times"));
    auto far_time = with({"--loss-times", "20,1000"});
    CHECK(far_time.exit_code == 2);
    CHECK_THAT(far_time.err, Catch::Contains("1000"));

    // A summary that is not one is refused before anything is signed.
    auto manifest = sb::util::read_file(dir / "model" / "manifest.json", 1 << 20);
    REQUIRE(manifest.ok());
    auto garbage = sb::site::attach_audit_summary(*manifest, "{\"verdict\": \"pass\"}");
    REQUIRE_FALSE(garbage.ok());
    CHECK_THAT(garbage.status().message(), Catch::Contains("audit summary"));
}

TEST_CASE("audit: the distance takes the worst window and body part", "[site][audit]") {
    // A 3-joint chain root -> a -> b plus a second child c of the root: parts {a, b} and {c}.
    sb::motion::Skeleton skeleton;
    for (auto [name, parent] : {std::pair{"root", -1}, {"a", 0}, {"b", 1}, {"c", 0}}) {
        sb::motion::Joint joint;
        joint.name = name;
        joint.parent = parent;
        skeleton.joints.push_back(joint);
    }
    const auto parts = sb::site::body_parts(skeleton);
    REQUIRE(parts.size() == 2);
    CHECK(parts[0] == std::vector<int>{1, 2});
    CHECK(parts[1] == std::vector<int>{3});

    const int frames = 8;
    std::vector<double> a(frames * 3 * 3, 0.0);
    CHECK(sb::site::worst_window_part_distance(a, a, frames, parts, 4) == 0.0);
    // Joint c 0.3 m off in frames 6 and 7 only: the last window of 4 frames holds both, so the
    // distance is sqrt((2 * 0.09) / (4 frames * 1 joint)) = 0.212 m; over one window of all
    // 8 frames it is diluted to 0.15 m.
    std::vector<double> b = a;
    for (int t : {6, 7}) b[static_cast<size_t>(t) * 9 + 2 * 3 + 0] = 0.3;
    CHECK(sb::site::worst_window_part_distance(a, b, frames, parts, 4) ==
          Approx(std::sqrt(0.18 / 4)));
    CHECK(sb::site::worst_window_part_distance(a, b, frames, parts, 100) ==
          Approx(std::sqrt(0.18 / 8)));
}
