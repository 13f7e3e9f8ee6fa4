#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "common/motion/bvh.h"
#include "common/motion/features.h"
#include "common/util/json.h"
#include "tests/coordinator/transfer/model_fixture.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using sb::test::run_process;

namespace {

// One store with two styles and a held-out input motion, shared by the test cases.
struct TransferFixture {
    sb::test::TempDir dir{"sbtransfer"};
    fs::path store = dir / "store";
    fs::path input = dir / "input" / "happy_000.bvh";
    TransferFixture() {
        sb::test::write_synth_walks(dir / "train_happy", "happy", 2, 1);
        sb::test::write_synth_walks(dir / "train_tired", "tired", 2, 1);
        sb::test::add_store_model(store, "happy", 1, dir / "train_happy", 1);
        sb::test::add_store_model(store, "tired", 1, dir / "train_tired", 2);
        // A second, newer happy model: the latest version is used unless --version says.
        sb::test::add_store_model(store, "happy", 2, dir / "train_happy", 3);
        // 100 frames at 60 fps, another seed than the training files.
        sb::test::write_synth_walks(dir / "input", "happy", 1, 7, 100, 60);
    }
    std::vector<std::string> command(const fs::path& out) const {
        return {sb::test::executable("coordinator").string(),
                "transfer",
                "--store",
                store.string(),
                "--from",
                "happy",
                "--to",
                "tired",
                "--motion",
                input.string(),
                "--out",
                out.string(),
                "--steps",
                "4"};
    }
};

TransferFixture& fixture() {
    static TransferFixture f;
    return f;
}

}  // namespace

TEST_CASE("coordinator transfer: writes BVH on the input skeleton at 30 fps, as long as the input",
          "[coordinator]") {
    auto& f = fixture();
    const fs::path out = f.dir / "out.bvh";
    auto args = f.command(out);
    args.push_back("--json");
    const auto result = run_process(args);
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
    const auto summary = sb::json::parse(result.out).value();
    CHECK(summary.find("method")->as_string() == "kmcg");
    CHECK(summary.find("from")->find("version")->as_int() == 2);
    CHECK(summary.find("to")->find("style")->as_string() == "tired");

    const auto input = sb::motion::read_bvh(f.input).value();
    const auto output = sb::motion::read_bvh(out).value();
    CHECK(output.fps == Approx(30.0));
    // 100 frames at 60 fps span 99/60 s: 50 frames at 30 fps.
    CHECK(output.frames() == 50);
    CHECK(summary.find("frames_out")->as_int() == 50);
    REQUIRE(output.skeleton.size() == input.skeleton.size());
    for (int j = 0; j < input.skeleton.size(); ++j) {
        CHECK(output.skeleton.joints[static_cast<size_t>(j)].name ==
              input.skeleton.joints[static_cast<size_t>(j)].name);
    }
}

TEST_CASE("coordinator transfer: vanilla and a pinned version work too", "[coordinator]") {
    auto& f = fixture();
    const fs::path out = f.dir / "vanilla.bvh";
    auto args = f.command(out);
    for (const char* extra : {"--method", "vanilla", "--from-version", "1", "--json"}) {
        args.push_back(extra);
    }
    const auto result = run_process(args);
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
    const auto summary = sb::json::parse(result.out).value();
    CHECK(summary.find("from")->find("version")->as_int() == 1);
    CHECK(summary.find("method")->as_string() == "vanilla");
    CHECK(summary.find("keyframe_frames")->as_array().empty());  // vanilla pins no frame
    CHECK(fs::exists(out));
}

TEST_CASE("coordinator transfer --json names the frames KMCG pinned to the source's poses",
          "[coordinator]") {
    auto& f = fixture();
    const fs::path out = f.dir / "pinned.bvh";
    auto args = f.command(out);
    // The paper's KMCG with a hard projection: the keyframes get the source's poses exactly and
    // nothing else is pulled towards the source.
    for (const char* extra :
         {"--keyframe-restyle", "0", "--content", "0", "--blend", "0", "--json"}) {
        args.push_back(extra);
    }
    const auto result = run_process(args);
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
    const auto summary = sb::json::parse(result.out).value();
    std::vector<int> keys;
    for (const auto& v : summary.find("keyframe_frames")->as_array()) {
        keys.push_back(static_cast<int>(v.as_int()));
    }
    REQUIRE(keys.size() == 2);  // 5 per 150 frames of 50

    // The input at the output's rate (100 frames at 60 fps: 50 at 30) and the output, in the
    // features a model sees; the motion channels (not the contact flags) are compared.
    const auto input = sb::motion::resample(sb::motion::read_bvh(f.input).value(), 30).value();
    const auto output = sb::motion::read_bvh(out).value();
    REQUIRE(output.frames() == input.frames());
    const auto layout = sb::motion::make_layout(input.skeleton).value();
    const auto before = sb::motion::encode_motion(layout, input).value();
    const auto after = sb::motion::encode_motion(layout, output).value();
    const auto contact = layout.contact_mask();
    const size_t features = static_cast<size_t>(layout.feature_dim());
    for (int t = 0; t < input.frames(); ++t) {
        double worst = 0.0;
        for (size_t c = 0; c < features; ++c) {
            if (contact[c]) continue;
            const size_t i = static_cast<size_t>(t) * features + c;
            worst = std::max(worst,
                             static_cast<double>(std::abs(before.features[i] - after.features[i])));
        }
        INFO("frame " << t << ": motion channels differ by up to " << worst);
        if (std::find(keys.begin(), keys.end(), t) != keys.end()) {
            CHECK(worst < 1e-3);  // BVH text and float rounding only
        } else {
            CHECK(worst > 1e-2);  // made by the (untrained) target model
        }
    }
}

TEST_CASE("coordinator transfer: refuses what it cannot do, naming the cause, writing nothing",
          "[coordinator]") {
    auto& f = fixture();
    const fs::path out = f.dir / "never.bvh";

    auto unknown = f.command(out);
    unknown[7] = "jazz";  // --to
    auto r = run_process(unknown);
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("style 'jazz' not in store") != std::string::npos);
    CHECK(r.err.find("happy, tired") != std::string::npos);

    auto missing = f.command(out);
    missing[9] = (f.dir / "nope.bvh").string();  // --motion
    r = run_process(missing);
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("nope.bvh") != std::string::npos);

    auto bad_method = f.command(out);
    bad_method.push_back("--method");
    bad_method.push_back("ddpm");
    r = run_process(bad_method);
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("vanilla, projection, kmcg") != std::string::npos);

    auto no_out = f.command(out);
    no_out.erase(no_out.begin() + 10, no_out.begin() + 12);  // --out OUT
    r = run_process(no_out);
    CHECK(r.exit_code == 2);
    CHECK_FALSE(fs::exists(out));
}

TEST_CASE("coordinator transfer: refuses two models whose feature layouts differ",
          "[coordinator]") {
    auto& f = fixture();
    // Same skeleton, but this site's features flag contacts of the left foot only.
    sb::test::add_store_model(f.store, "onefoot", 1, f.dir / "train_tired", 4, {"LeftFoot"});
    const fs::path out = f.dir / "mismatch.bvh";
    auto args = f.command(out);
    args[7] = "onefoot";
    const auto r = run_process(args);
    INFO(r.err);
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("cannot be bridged") != std::string::npos);
    CHECK(r.err.find("contact") != std::string::npos);
    CHECK_FALSE(fs::exists(out));
}
