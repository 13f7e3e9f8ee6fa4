#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

std::string site_trainer() { return sb::test::executable("site_trainer").string(); }

// Synthetic clips of `style` in dir/data and a tiny model trained on them for a few steps in
// dir/model (the samples' content is not judged here, only what sample writes).
void train_tiny(const TempDir& dir, const std::string& style) {
    auto synth = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                        (dir / "data").string(), "--style", style, "--clips", "2",
                                        "--seed", "4", "--frames", "150"});
    INFO(synth.err);
    REQUIRE(synth.exit_code == 0);
    auto trained = sb::test::run_process(
        {site_trainer(), "train", "--data", (dir / "data").string(), "--style", style, "--out",
         (dir / "model").string(), "--preset", "tiny", "--steps", "3", "--batch", "4"});
    INFO(trained.err);
    REQUIRE(trained.exit_code == 0);
}

sb::test::ProcessResult sample(const TempDir& dir, const std::string& out,
                               std::vector<std::string> extra) {
    std::vector<std::string> argv = {site_trainer(), "sample",
                                     "--model",      (dir / "model").string(),
                                     "--out",        (dir / out).string(),
                                     "--steps",      "10",
                                     "--json"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return sb::test::run_process(argv);
}

// A member of a JSON object that must be there.
const sb::json::Value& member(const sb::json::Value& object, const std::string& key) {
    const sb::json::Value* value = object.find(key);
    INFO("JSON member " << key);
    REQUIRE(value != nullptr);
    return *value;
}

std::string slurp(const std::filesystem::path& path) {
    auto bytes = sb::util::read_file(path, 1 << 26);
    REQUIRE(bytes.ok());
    return *bytes;
}

}  // namespace

TEST_CASE("sample: writes --count BVH motions on the model's skeleton, the same for the same seed",
          "[site][sample]") {
    TempDir dir;
    train_tiny(dir, "sneaky");
    auto model = sb::model::load_model_dir(dir / "model");
    REQUIRE(model.ok());

    auto first = sample(dir, "a", {"--count", "3", "--seed", "5"});
    INFO(first.err);
    REQUIRE(first.exit_code == 0);
    auto report = sb::json::parse(first.out);
    REQUIRE(report.ok());
    CHECK(member(*report, "style").as_string() == "sneaky");
    CHECK(member(*report, "condition").as_string() == "straight_walk");
    const auto& files = member(*report, "files").as_array();
    REQUIRE(files.size() == 3);
    for (const auto& file : files) {
        const std::filesystem::path path = file.as_string();
        INFO(path);
        CHECK(path.parent_path() == dir / "a");
        auto motion = sb::motion::read_bvh(path);
        REQUIRE(motion.ok());
        CHECK(motion->frames() == model->manifest.architecture.frames);
        CHECK(motion->fps == Approx(model->layout.fps));
        REQUIRE(motion->skeleton.joints.size() == model->layout.skeleton.joints.size());
        for (size_t j = 0; j < motion->skeleton.joints.size(); ++j) {
            CHECK(motion->skeleton.joints[j].name == model->layout.skeleton.joints[j].name);
        }
        for (const auto& p : motion->root_position) {
            CHECK((std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)));
        }
    }
    CHECK(slurp(files[0].as_string()) != slurp(files[1].as_string()));

    // Same seed, same bytes; another seed, other motions.
    auto again = sample(dir, "b", {"--count", "3", "--seed", "5"});
    REQUIRE(again.exit_code == 0);
    auto other = sample(dir, "c", {"--count", "3", "--seed", "6"});
    REQUIRE(other.exit_code == 0);
    for (const auto& file : files) {
        const auto name = std::filesystem::path(file.as_string()).filename().string();
        INFO(name);
        CHECK(slurp(dir / "a" / name) == slurp(dir / "b" / name));
        CHECK(slurp(dir / "a" / name) != slurp(dir / "c" / name));
    }

    // Conditions from the site's clips.
    auto from_data = sample(dir, "d", {"--count", "2", "--data", (dir / "data").string()});
    INFO(from_data.err);
    REQUIRE(from_data.exit_code == 0);
    auto data_report = sb::json::parse(from_data.out);
    REQUIRE(data_report.ok());
    CHECK(member(*data_report, "condition").as_string() == "data");
    CHECK(member(*data_report, "files").as_array().size() == 2);
}

TEST_CASE("sample: a missing model or bad options are refused with the cause", "[site][sample]") {
    TempDir dir;
    auto missing = sample(dir, "out", {});
    CHECK(missing.exit_code == 1);
    CHECK_THAT(missing.err, Catch::Contains((dir / "model").string()));
    CHECK_FALSE(std::filesystem::exists(dir / "out"));

    auto zero = sample(dir, "out", {"--count", "0"});
    CHECK(zero.exit_code == 2);
    CHECK_THAT(zero.err, Catch::Contains("--count"));
    auto no_model =
        sb::test::run_process({site_trainer(), "sample", "--out", (dir / "out").string()});
    CHECK(no_model.exit_code == 2);
    CHECK_THAT(no_model.err, Catch::Contains("--model"));
}
