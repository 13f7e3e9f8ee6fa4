#include "common/motion/dataset.h"

#include <catch2/catch.hpp>
#include <fstream>

#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

void write_walk(const std::filesystem::path& path, int frames, double fps = 30,
                double speed = 1.2) {
    sb::test::WalkOptions o;
    o.frames = frames;
    o.fps = fps;
    o.speed = speed;
    REQUIRE(write_bvh(path, sb::test::procedural_walk(o)).ok());
}

}  // namespace

TEST_CASE("dataset: clips of 150 frames with stride 8 from every file", "[motion][dataset]") {
    sb::test::TempDir dir;
    write_walk(dir / "a.bvh", 200);       // 200 frames: starts 0, 8, ..., 48 -> 7 clips
    write_walk(dir / "b.BVH", 800, 120);  // 800 at 120 fps -> 200 at 30 fps -> 7 clips
    write_walk(dir / "short.bvh", 100);   // shorter than a clip: reported, no clips
    { std::ofstream(dir / "notes.txt") << "not motion"; }
    auto dataset = load_clips(dir.path());
    REQUIRE(dataset.ok());
    REQUIRE(dataset->files.size() == 3);
    CHECK(dataset->failed_files() == 0);
    const FileReport& a = dataset->files[0];
    CHECK(a.path.filename() == "a.bvh");
    CHECK(a.frames_in == 200);
    CHECK(a.fps_in == 30);
    CHECK(a.joints == 21);
    CHECK(a.clips == 7);
    const FileReport& b = dataset->files[1];
    CHECK(b.fps_in == 120);
    CHECK(b.frames_out == 200);
    CHECK(b.clips == 7);
    const FileReport& s = dataset->files[2];
    CHECK(s.clips == 0);
    CHECK(s.status.ok());
    CHECK_THAT(s.note, Catch::Contains("shorter than one clip (100 < 150 frames at 30 fps)"));
    REQUIRE(dataset->clips.size() == 14);
    size_t f = static_cast<size_t>(dataset->layout.feature_dim());
    for (const Clip& c : dataset->clips) {
        CHECK(c.features.size() == 150 * f);
        CHECK(c.condition.size() == 150 * 3);
    }
    CHECK(dataset->clips[1].start_frame == 8);
    CHECK(dataset->clips[1].file == "a.bvh");
    // A clip is the file's features from its start frame: frame 8 of a.bvh == frame 0 of clip 1.
    CHECK(std::equal(dataset->clips[1].features.begin(),
                     dataset->clips[1].features.begin() + static_cast<std::ptrdiff_t>(f),
                     dataset->clips[0].features.begin() + static_cast<std::ptrdiff_t>(8 * f)));

    ClipOptions options;
    options.frames = 60;
    options.stride = 30;
    auto small = load_clips(dir.path(), options);
    REQUIRE(small.ok());
    CHECK(small->files[0].clips == 5);  // starts 0, 30, 60, 90, 120 (+60 <= 200)
    CHECK(small->files[2].clips == 2);  // 100 frames: 0, 30
}

TEST_CASE("dataset: a broken file is reported and the others still read",
          "[motion][dataset][bad-input]") {
    sb::test::TempDir dir;
    write_walk(dir / "good.bvh", 160);
    std::filesystem::copy_file(sb::test::data_dir() / "bvh" / "broken" / "truncated_frame.bvh",
                               dir / "broken.bvh");
    auto scan = scan_clips(dir.path());
    REQUIRE(scan.ok());
    REQUIRE(scan->files.size() == 2);
    CHECK(scan->failed_files() == 1);
    CHECK_THAT(scan->files[0].status.message(),
               Catch::Contains("broken.bvh:40: expected 18 channel values, found 12"));
    CHECK(scan->files[1].clips == 2);
    CHECK(scan->clips.size() == 2);
    auto strict = load_clips(dir.path());
    REQUIRE_FALSE(strict.ok());
    CHECK_THAT(strict.status().message(),
               Catch::Contains("broken.bvh:40: expected 18 channel values"));
    CHECK_THAT(strict.status().message(), Catch::Contains("site_trainer inspect"));
}

TEST_CASE("dataset: a file with another skeleton is refused, naming it and the difference",
          "[motion][dataset][bad-input]") {
    sb::test::TempDir dir;
    write_walk(dir / "a.bvh", 160);
    Motion other = sb::test::procedural_walk({});
    other.skeleton.joints[2].name = "LeftKnee";
    REQUIRE(write_bvh(dir / "b.bvh", other).ok());
    auto scan = scan_clips(dir.path());
    REQUIRE(scan.ok());
    CHECK(scan->files[0].status.ok());
    CHECK_THAT(
        scan->files[1].status.message(),
        Catch::Contains("b.bvh: skeleton differs from the dataset's: joint 2 is 'LeftLeg' in "
                        "the dataset and 'LeftKnee' in this file (the dataset's is a.bvh)"));
    auto strict = load_clips(dir.path());
    REQUIRE_FALSE(strict.ok());
    CHECK_THAT(strict.status().message(), Catch::Contains("b.bvh: skeleton differs"));
}

TEST_CASE("dataset: with mixed skeletons each file is read on its own, its clips left out",
          "[motion][dataset]") {
    sb::test::TempDir dir;
    write_walk(dir / "a.bvh", 160);
    Motion other = sb::test::procedural_walk({});
    other.skeleton.joints[2].name = "LeftKnee";
    REQUIRE(write_bvh(dir / "b.bvh", other).ok());
    ClipOptions options;
    options.mixed_skeletons = true;
    auto scan = scan_clips(dir.path(), options);
    REQUIRE(scan.ok());
    CHECK(scan->failed_files() == 0);
    CHECK(scan->files[1].clips == 1);
    CHECK_THAT(
        scan->files[1].note,
        Catch::Contains("own skeleton, clips not in the dataset (skeleton: joint 2 is 'LeftLeg' "
                        "in a.bvh and 'LeftKnee' in this file)"));
    // The dataset holds a.bvh's clips only: one skeleton, one feature layout.
    CHECK(scan->clips.size() == static_cast<size_t>(scan->files[0].clips));
    for (const Clip& c : scan->clips) CHECK(c.file == "a.bvh");
}

TEST_CASE("dataset: directory problems are clear errors", "[motion][dataset][bad-input]") {
    sb::test::TempDir dir;
    auto missing = load_clips(dir / "nope");
    REQUIRE_FALSE(missing.ok());
    CHECK_THAT(missing.status().message(), Catch::Contains("no such directory"));
    auto empty = load_clips(dir.path());
    REQUIRE_FALSE(empty.ok());
    CHECK_THAT(empty.status().message(), Catch::Contains("no .bvh files"));
    write_walk(dir / "short.bvh", 40);
    auto too_short = load_clips(dir.path());
    REQUIRE_FALSE(too_short.ok());
    CHECK_THAT(too_short.status().message(),
               Catch::Contains("no file is long enough for one clip"));
    ClipOptions bad;
    bad.stride = 0;
    CHECK_FALSE(load_clips(dir.path(), bad).ok());
}

TEST_CASE("dataset: standardization statistics, floored std, JSON round trip",
          "[motion][dataset]") {
    FeatureLayout layout = *make_layout(sb::test::humanoid_skeleton());
    size_t f = static_cast<size_t>(layout.feature_dim());
    // Two clips of two frames: channel 0 takes 1, 3, 5, 7 (mean 4, std sqrt(5)); others constant.
    std::vector<Clip> clips(2);
    for (size_t c = 0; c < 2; ++c) {
        clips[c].features.assign(2 * f, 0.5f);
        clips[c].condition.assign(2 * 3, -2.0f);
        clips[c].features[0] = static_cast<float>(1 + 4 * c);
        clips[c].features[f] = static_cast<float>(3 + 4 * c);
        clips[c].condition[2] = static_cast<float>(c);  // yaw rate 0, 0, 1, 1: std 0.5
        clips[c].condition[5] = static_cast<float>(c);
    }
    auto s = compute_standardization(clips, layout);
    REQUIRE(s.ok());
    CHECK(s->feature_mean[0] == Approx(4));
    CHECK(s->feature_std[0] == Approx(std::sqrt(5.0)));
    CHECK(s->feature_mean[1] == Approx(0.5));
    CHECK(s->feature_std[1] == Approx(kDefaultMinStd));  // constant channel: floored
    CHECK(s->condition_mean[0] == Approx(-2));
    CHECK(s->condition_std[2] == Approx(0.5));
    std::vector<float> values = clips[1].features;
    s->standardize_features(values);
    CHECK(values[0] == Approx((5 - 4) / std::sqrt(5.0)));
    CHECK(values[1] == Approx(0));
    s->unstandardize_features(values);
    CHECK(values[0] == Approx(5));

    auto text = sb::json::dump(s->to_json());
    auto back = Standardization::from_json(*sb::json::parse(text));
    REQUIRE(back.ok());
    CHECK(*back == *s);  // bit-exact floats
    sb::json::Value damaged = s->to_json();
    damaged["feature_std"].as_array()[3] = 0.0;
    auto refused = Standardization::from_json(damaged);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("feature_std"));
    CHECK_FALSE(compute_standardization({}, layout).ok());
}

TEST_CASE("dataset: real clips standardize to zero mean and unit variance where they vary",
          "[motion][dataset]") {
    sb::test::TempDir dir;
    write_walk(dir / "a.bvh", 300);
    write_walk(dir / "b.bvh", 300, 30, 0.8);
    auto dataset = load_clips(dir.path());
    REQUIRE(dataset.ok());
    auto s = compute_standardization(dataset->clips, dataset->layout);
    REQUIRE(s.ok());
    size_t f = static_cast<size_t>(dataset->layout.feature_dim());
    double sum0 = 0;
    size_t rows = 0;
    for (Clip c : dataset->clips) {
        s->standardize_features(c.features);
        for (size_t t = 0; t < c.features.size() / f; ++t) sum0 += c.features[t * f];
        rows += c.features.size() / f;
    }
    CHECK(std::fabs(sum0 / static_cast<double>(rows)) < 1e-3);  // root height centred
    CHECK(s->condition_std[1] > 0.1);  // forward speed varies between the files
}
