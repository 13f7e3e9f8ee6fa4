#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "common/util/fs.h"
#include "common/util/json.h"
#include "tests/coordinator/transfer/model_fixture.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using sb::test::run_process;

namespace {

struct EvaluateFixture {
    sb::test::TempDir dir{"sbevaluate"};
    fs::path store = dir / "store";
    fs::path heldout = dir / "heldout";
    EvaluateFixture() {
        const std::vector<std::string> styles = {"happy", "sneaky", "tired"};
        for (const std::string& style : styles) {
            const fs::path train = dir / "train" / style;
            sb::test::write_synth_walks(train, style, 1, 1);
            sb::test::add_store_model(store, style, 1, train, 5);
            // Held-out motions come from another seed than the training files: 2 files of 200
            // frames give 6 non-overlapping clips of 60 frames per style.
            sb::test::write_synth_walks(heldout / style, style, 2, 99);
        }
    }
    std::vector<std::string> command(const std::string& sources = "3") const {
        return {sb::test::executable("evaluate").string(),
                "--data",
                heldout.string(),
                "--store",
                store.string(),
                "--sources",
                sources,
                "--references",
                "3",
                "--steps",
                "3"};
    }
};

EvaluateFixture& fixture() {
    static EvaluateFixture f;
    return f;
}

}  // namespace

TEST_CASE("evaluate: every ordered pair and method gets finite numbers, with the protocol",
          "[examples]") {
    auto args = fixture().command();
    args.push_back("--json");
    const auto r = run_process(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const auto root = sb::json::parse(r.out).value();
    const auto& protocol = *root.find("protocol");
    CHECK(protocol.find("clip_frames")->as_int() == 60);
    CHECK(protocol.find("sources")->as_int() == 3);
    CHECK(protocol.find("references")->as_int() == 3);
    CHECK(protocol.find("steps")->as_int() == 3);
    CHECK(protocol.find("measurement_noise")->as_string() == "fresh");
    CHECK(protocol.find("keyframe_restyle")->as_double() == Approx(0.75));
    CHECK(protocol.find("content")->as_double() == Approx(0.4));
    CHECK(protocol.find("renoise_time")->as_int() == 200);
    CHECK(protocol.find("invert_time")->as_int() == 400);
    CHECK(protocol.find("path_guidance")->as_double() == 0.4);
    REQUIRE(root.find("styles")->as_array().size() == 3);
    for (const auto& s : root.find("styles")->as_array())
        CHECK(s.find("heldout_clips")->as_int() == 6);
    const auto& pairs = root.find("pairs")->as_array();
    REQUIRE(pairs.size() == 6);
    for (const auto& p : pairs) {
        CHECK(p.find("from")->as_string() != p.find("to")->as_string());
        for (const char* method : {"vanilla", "kmcg"}) {
            const auto* m = p.find("methods")->find(method);
            REQUIRE(m != nullptr);
            for (const char* key : {"fmd_target", "fmd_source", "fmd_body_target",
                                    "fmd_body_source", "fpd", "fpd_unpinned", "cycle_l2",
                                    "mean_joint_speed_m_per_s", "mean_joint_accel_m_per_s2"}) {
                const double v = m->find(key)->as_double();
                CHECK(std::isfinite(v));
                CHECK(v >= 0.0);
            }
            // Untrained target models do not produce the source's motion.
            CHECK(m->find("fmd_target")->as_double() > 0.0);
            CHECK(m->find("cycle_l2")->as_double() > 0.0);
            // The body FMD leaves the path out: still a distance between different motions.
            CHECK(m->find("fmd_body_target")->as_double() > 0.0);
            CHECK(m->find("mean_joint_speed_m_per_s")->as_double() > 0.0);
        }
    }
    CHECK(root.find("mean")->find("kmcg") != nullptr);
}

TEST_CASE(
    "evaluate: the text report prints both tables, the pairs and the checks, and "
    "--json-out writes the same run's numbers",
    "[examples]") {
    const fs::path numbers = fixture().dir / "numbers.json";
    auto args = fixture().command();
    for (const char* a : {"--no-cycle", "--styles", "happy,tired", "--json-out"}) args.push_back(a);
    args.push_back(numbers.string());
    const auto r = run_process(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    for (const char* text :
         {"Protocol", "Table 1", "Table 2", "happy -> tired", "tired -> happy",
          "of the transferred motions to the TARGET and to the SOURCE", "body FMD", "Checks",
          "(not run)", "not run (--no-cycle)", "Posture classifier", "Inverted latents",
          "keyframe restyle 0.75, content 0.4", "renoise to t = 200", "inverted to t = 400"}) {
        CHECK(r.out.find(text) != std::string::npos);
    }
    const auto root = sb::json::parse(sb::util::read_file(numbers, 1u << 24).value()).value();
    CHECK(root.find("protocol")->find("cycle")->as_bool() == false);
    const auto& pairs = root.find("pairs")->as_array();
    REQUIRE(pairs.size() == 2);
    // The file holds the numbers the tables show (4 decimals in the text).
    char fpd[32];
    std::snprintf(fpd, sizeof fpd, "%.4f",
                  pairs[0].find("methods")->find("kmcg")->find("fpd")->as_double());
    CHECK(r.out.find(fpd) != std::string::npos);
}

TEST_CASE(
    "evaluate: --generated adds the target model's samples on the sources' paths, "
    "the same for the same seed",
    "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--generated", "--no-cycle", "--styles", "happy,tired", "--methods",
                          "vanilla", "--json"}) {
        args.push_back(a);
    }
    const auto first = run_process(args);
    INFO(first.err);
    REQUIRE(first.exit_code == 0);
    const auto root = sb::json::parse(first.out).value();
    CHECK(root.find("protocol")->find("generated")->as_bool());
    const auto& pairs = root.find("pairs")->as_array();
    REQUIRE(pairs.size() == 2);
    for (const auto& p : pairs) {
        const auto* generated = p.find("methods")->find("generated");
        const auto* vanilla = p.find("methods")->find("vanilla");
        REQUIRE(generated != nullptr);
        REQUIRE(vanilla != nullptr);
        for (const char* key : {"fmd_target", "fmd_source", "fpd", "mean_joint_speed_m_per_s"}) {
            const double v = generated->find(key)->as_double();
            CHECK(std::isfinite(v));
            CHECK(v > 0.0);
        }
        // Fresh noise, not the sources' inversion: other motions than vanilla's.
        CHECK(generated->find("fmd_target")->as_double() !=
              vanilla->find("fmd_target")->as_double());
    }
    CHECK(root.find("mean")->find("generated") != nullptr);
    const auto second = run_process(args);
    REQUIRE(second.exit_code == 0);
    const auto again = sb::json::parse(second.out).value();
    for (size_t i = 0; i < pairs.size(); ++i) {
        const auto* a = pairs[i].find("methods")->find("generated");
        const auto* b = again.find("pairs")->as_array()[i].find("methods")->find("generated");
        for (const char* key : {"fmd_target", "fmd_source", "fpd"}) {
            CHECK(a->find(key)->as_double() == b->find(key)->as_double());
        }
    }

    // The text report names the row and what it is.
    args.pop_back();
    const auto text = run_process(args);
    REQUIRE(text.exit_code == 0);
    CHECK(text.out.find("generated: the target model sampled from noise") != std::string::npos);
    CHECK(text.out.find("  generated ") != std::string::npos);
}

TEST_CASE(
    "evaluate: --restyled scores the sources restyled without diffusion and at restyle 0 the "
    "source itself",
    "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--restyled", "--no-cycle", "--styles", "happy,tired", "--methods",
                          "vanilla", "--json"}) {
        args.push_back(a);
    }
    auto run = [&](const std::vector<std::string>& extra) {
        auto full = args;
        full.insert(full.end(), extra.begin(), extra.end());
        const auto r = run_process(full);
        INFO(r.err);
        REQUIRE(r.exit_code == 0);
        return sb::json::parse(r.out).value();
    };
    const auto moved = run({});
    const auto kept = run({"--keyframe-restyle", "0"});
    CHECK(moved.find("protocol")->find("restyled")->as_bool());
    for (size_t i = 0; i < 2; ++i) {
        const auto& pair = moved.find("pairs")->as_array()[i];
        const auto* restyled = pair.find("methods")->find("restyled");
        const auto* source = pair.find("methods")->find("source");
        REQUIRE(restyled != nullptr);
        // The styles' statistics differ, so restyling moves the poses.
        CHECK(restyled->find("pose_error_cm")->as_double() > 0.1);
        CHECK(restyled->find("pose_error_keyframes_cm")->as_double() > 0.1);
        const auto* unmoved = kept.find("pairs")->as_array()[i].find("methods")->find("restyled");
        CHECK(unmoved->find("pose_error_cm")->as_double() < 1e-3);
        CHECK(unmoved->find("fmd_target")->as_double() ==
              Approx(source->find("fmd_target")->as_double()).epsilon(1e-3));
    }
}

TEST_CASE(
    "evaluate: the untransferred sources are a row of their own, with posture, pose error "
    "and latent statistics beside every method",
    "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--no-cycle", "--styles", "happy,tired", "--json"}) args.push_back(a);
    const auto r = run_process(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const auto root = sb::json::parse(r.out).value();
    for (const auto& s : root.find("styles")->as_array()) {
        const double loo = s.find("posture_leave_one_out_accuracy")->as_double();
        CHECK(loo >= 0.0);
        CHECK(loo <= 1.0);
        // Untrained models invert to something, but not to white noise of unit spread exactly.
        const auto* latent = s.find("latent");
        REQUIRE(latent != nullptr);
        CHECK(latent->find("rms_std")->as_double() > 0.0);
        CHECK(std::isfinite(latent->find("mean_lag1_autocorrelation")->as_double()));
    }
    for (const auto& p : root.find("pairs")->as_array()) {
        const auto* source = p.find("methods")->find("source");
        REQUIRE(source != nullptr);
        // The untransferred row is the sources themselves: its FMD to the target is the
        // pair's untransferred FMD, and it has no pose error against itself.
        CHECK(source->find("fmd_target")->as_double() ==
              Approx(p.find("fmd_untransferred")->as_double()).epsilon(1e-9));
        CHECK(source->find("pose_error_cm")->as_double() == Approx(0.0).margin(1e-9));
        const auto* vanilla = p.find("methods")->find("vanilla");
        CHECK(vanilla->find("pose_error_cm")->as_double() > 0.1);  // untrained: not the source
        const double share = vanilla->find("target_posture_share")->as_double();
        CHECK(share >= 0.0);
        CHECK(share <= 1.0);
    }
    // A pure change of mean posture costs the same each way, and styles that differ in posture
    // (the synthetic happy walker is upright, the tired one stooped) cost more than nothing.
    const auto& pairs = root.find("pairs")->as_array();
    REQUIRE(pairs.size() == 2);
    const double there = pairs[0].find("posture_shift_cm")->as_double();
    const double back = pairs[1].find("posture_shift_cm")->as_double();
    CHECK(there > 0.5);
    CHECK(back == Approx(there).epsilon(1e-9));
}

TEST_CASE("evaluate: --steps-sweep reruns every pair at each step count", "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--no-cycle", "--styles", "happy,tired", "--methods", "vanilla",
                          "--steps-sweep", "2,4", "--json"}) {
        args.push_back(a);
    }
    const auto r = run_process(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const auto root = sb::json::parse(r.out).value();
    const auto& sweep = root.find("steps_sweep")->as_array();
    REQUIRE(sweep.size() == 2);
    CHECK(sweep[0].find("steps")->as_int() == 2);
    CHECK(sweep[1].find("steps")->as_int() == 4);
    for (const auto& row : sweep) {
        CHECK(row.find("method")->as_string() == "vanilla");
        REQUIRE(row.find("pair_fmd_target")->as_array().size() == 2);
        CHECK(row.find("fmd_target")->as_double() > 0.0);
    }
    // Different step counts are different transfers.
    CHECK(sweep[0].find("fmd_target")->as_double() != sweep[1].find("fmd_target")->as_double());

    auto bad = fixture().command();
    for (const char* a : {"--steps-sweep", "10,x"}) bad.push_back(a);
    const auto refused = run_process(bad);
    CHECK(refused.exit_code == 2);
    CHECK(refused.err.find("--steps-sweep") != std::string::npos);
}

TEST_CASE("evaluate: --json and --json-out together is a usage error", "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--json", "--json-out", "x.json"}) args.push_back(a);
    const auto r = run_process(args);
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("--json-out") != std::string::npos);
}

TEST_CASE("evaluate: too few held-out clips for the protocol is an error that says so",
          "[examples]") {
    // --sources 5 + --references 3 > 6 clips
    const auto r = run_process(fixture().command("5"));
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("the protocol needs 8") != std::string::npos);
}

TEST_CASE("evaluate: an unknown --noise is an error naming the choices", "[examples]") {
    auto args = fixture().command();
    for (const char* a : {"--noise", "sideways"}) args.push_back(a);
    const auto r = run_process(args);
    CHECK(r.exit_code != 0);
    CHECK(r.err.find("fresh, predicted") != std::string::npos);
}
