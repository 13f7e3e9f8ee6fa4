#include <catch2/catch.hpp>
#include <fstream>
#include <map>

#include "common/motion/bvh.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb;

namespace {

test::ProcessResult inspect(const std::vector<std::string>& args) {
    std::vector<std::string> argv = {test::executable("site_trainer").string(), "inspect"};
    argv.insert(argv.end(), args.begin(), args.end());
    return test::run_process(argv);
}

// A site's directory: a 30 fps walk, a 120 fps centimetre file with a Reference root, a file too
// short for a clip.
void write_site(const test::TempDir& dir) {
    test::WalkOptions a;
    a.frames = 200;
    REQUIRE(motion::write_bvh(dir / "walk_a.bvh", test::procedural_walk(a)).ok());
    test::WalkOptions b;
    b.fps = 120;
    b.frames = 800;
    b.turn_rate = 1.2;
    b.reference_root = true;
    REQUIRE(motion::write_bvh(dir / "walk_b_120fps.bvh", test::procedural_walk(b)).ok());
    test::WalkOptions c;
    c.frames = 90;
    REQUIRE(motion::write_bvh(dir / "walk_c_short.bvh", test::procedural_walk(c)).ok());
}

}  // namespace

TEST_CASE("inspect: reports every file and exits 0 when all are good", "[site][inspect]") {
    test::TempDir dir;
    write_site(dir);
    auto r = inspect({"--data", dir.path().string()});
    INFO(r.out << r.err);
    CHECK(r.exit_code == 0);
    CHECK_THAT(r.out, Catch::Contains("walk_a.bvh"));
    CHECK_THAT(r.out,
               Catch::Matches("(.|\n)*walk_a.bvh +200 +30 +21 +cm +Y +1\\.[0-9]+m +7 +ok(.|\n)*"));
    CHECK_THAT(
        r.out,
        Catch::Matches("(.|\n)*walk_b_120fps.bvh +800 +120 +21 +cm +Y +1\\.[0-9]+m +7 +ok(.|\n)*"));
    CHECK_THAT(r.out, Catch::Contains("shorter than one clip (90 < 150 frames at 30 fps)"));
    CHECK_THAT(r.out,
               Catch::Contains(
                   "summary: 3 files, 3 ok, 0 failed; 14 clips of 150 frames at 30 fps, stride 8"));
    // Nothing is written without --reconstruct.
    CHECK(std::distance(std::filesystem::directory_iterator(dir.path()), {}) == 3);
}

TEST_CASE("inspect: a broken file is reported with file:line, the others still inspected, exit 1",
          "[site][inspect][bad-input]") {
    test::TempDir dir;
    write_site(dir);
    std::filesystem::copy_file(test::data_dir() / "bvh" / "broken" / "nan_value.bvh",
                               dir / "broken.bvh");
    auto r = inspect({"--data", dir.path().string()});
    CHECK(r.exit_code == 1);
    CHECK_THAT(
        r.out,
        Catch::Contains(
            "broken.bvh:39: value 7 ('nan', Zrotation of joint 'LeftLeg') is not a finite number"));
    CHECK_THAT(r.out,
               Catch::Matches("(.|\n)*walk_a.bvh +200 +30 +21 +cm +Y +1\\.[0-9]+m +7 +ok(.|\n)*"));
    CHECK_THAT(r.out, Catch::Contains("4 files, 3 ok, 1 failed; 14 clips"));
    CHECK_THAT(r.err,
               Catch::Contains("site_trainer: error: 1 of 4 files failed (first: broken.bvh)"));
}

TEST_CASE("inspect --json --reconstruct: machine-readable report and decoded BVH files",
          "[site][inspect]") {
    test::TempDir dir;
    write_site(dir);
    test::TempDir out;
    auto r = inspect(
        {"--data", dir.path().string(), "--json", "--reconstruct", (out / "recon").string()});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    auto report = json::parse(r.out);
    REQUIRE(report.ok());
    const json::Object& o = report->as_object();
    CHECK(o.at("fps").as_double() == 30);
    CHECK(o.at("clip_frames").as_int() == 150);
    const json::Array& files = o.at("files").as_array();
    REQUIRE(files.size() == 3);
    const json::Object& b = files[1].as_object();
    CHECK(b.at("file").as_string() == "walk_b_120fps.bvh");
    CHECK(b.at("ok").as_bool());
    CHECK(b.at("frames").as_int() == 800);
    CHECK(b.at("fps").as_double() == 120);
    CHECK(b.at("frames_resampled").as_int() == 200);
    CHECK(b.at("clips").as_int() == 7);
    CHECK(b.at("error").is_null());
    const json::Object& summary = o.at("summary").as_object();
    CHECK(summary.at("ok").as_int() == 3);
    CHECK(summary.at("failed").as_int() == 0);
    CHECK(summary.at("clips").as_int() == 14);
    CHECK(summary.at("joints").as_int() == 21);
    CHECK(summary.at("contact_joints").as_array().size() == 4);
    for (const json::Value& f : files) {
        const json::Object& file = f.as_object();
        INFO(file.at("file").as_string());
        const json::Object& rec = file.at("reconstruction").as_object();
        // What `inspect --reconstruct` promises: joints within 1 mm, root path within 1 cm.
        CHECK(rec.at("joint_error_mm_max").as_double() < 1.0);
        CHECK(rec.at("root_error_cm_max").as_double() < 1.0);
        // The written file is a 30 fps BVH on the source skeleton that matches the resampled
        // original as reported.
        auto decoded = motion::read_bvh(rec.at("output").as_string());
        REQUIRE(decoded.ok());
        CHECK(decoded->fps == 30);
        auto source = motion::read_bvh(file.at("path").as_string());
        REQUIRE(source.ok());
        CHECK(decoded->skeleton.static_roots.size() == source->skeleton.static_roots.size());
        CHECK(decoded->skeleton.file_unit_in_metres == source->skeleton.file_unit_in_metres);
        auto resampled = motion::resample(*source, 30);
        REQUIRE(resampled.ok());
        auto error = motion::measure_motion_error(*resampled, *decoded);
        REQUIRE(error.ok());
        CHECK(error->joint_max_mm < 1.0);
        CHECK(error->root_max_cm < 1.0);
    }
}

TEST_CASE("inspect: usage errors exit 2, a missing directory exits 1",
          "[site][inspect][bad-input]") {
    auto no_data = inspect({});
    CHECK(no_data.exit_code == 2);
    CHECK_THAT(no_data.err, Catch::Contains("missing required option --data"));
    auto unknown = inspect({"--data", "x", "--frobnicate"});
    CHECK(unknown.exit_code == 2);
    auto bad_stride = inspect({"--data", "x", "--stride", "0"});
    CHECK(bad_stride.exit_code == 2);
    test::TempDir dir;
    auto missing = inspect({"--data", (dir / "nope").string()});
    CHECK(missing.exit_code == 1);
    CHECK_THAT(missing.err, Catch::Contains("no such directory"));
    auto bad_unit = inspect({"--data", "x", "--unit", "feet"});
    CHECK(bad_unit.exit_code == 2);
    CHECK_THAT(
        bad_unit.err,
        Catch::Contains("--unit: length unit 'feet' is not one of auto, m, cm, mm, in, cmu"));
    auto bad_up = inspect({"--data", "x", "--up", "w"});
    CHECK(bad_up.exit_code == 2);
    CHECK_THAT(bad_up.err,
               Catch::Contains("--up: up axis 'w' is not one of auto, y, z, -y, -z, x, -x"));
    auto help = inspect({"--help"});
    CHECK(help.exit_code == 0);
    CHECK_THAT(help.out, Catch::Contains("--reconstruct OUT_DIR"));
    auto same = inspect({"--data", dir.path().string(), "--reconstruct", dir.path().string()});
    CHECK(same.exit_code == 1);
    CHECK_THAT(same.err, Catch::Contains("would overwrite the originals"));
}

TEST_CASE(
    "inspect --reconstruct round-trips the synthetic data at 30 and 120 fps within 1 mm / 1 cm",
    "[site][inspect]") {
    // The same promise on the embedded synthetic dataset (examples/synth_motion).
    test::TempDir dir;
    for (const std::string fps : {"30", "120"}) {
        INFO(fps << " fps");
        std::filesystem::path data = dir / ("synth" + fps);
        auto synth =
            test::run_process({test::executable("synth_motion").string(), "--out", data.string(),
                               "--style", "neutral", "--clips", "2", "--seed", "5", "--fps", fps});
        REQUIRE(synth.exit_code == 0);
        auto r = inspect(
            {"--data", data.string(), "--json", "--reconstruct", (dir / ("recon" + fps)).string()});
        INFO(r.err);
        REQUIRE(r.exit_code == 0);
        auto report = json::parse(r.out);
        REQUIRE(report.ok());
        const json::Array& files = report->as_object().at("files").as_array();
        REQUIRE(files.size() == 2);
        for (const json::Value& f : files) {
            const json::Object& file = f.as_object();
            CHECK(file.at("fps").as_double() == std::stod(fps));
            CHECK(file.at("clips").as_int() > 0);
            const json::Object& rec = file.at("reconstruction").as_object();
            CHECK(rec.at("joint_error_mm_max").as_double() < 1.0);
            CHECK(rec.at("root_error_cm_max").as_double() < 1.0);
            // Both feet touch the ground part of the time (contact thresholds suit the data).
            for (const auto& [joint, share] : file.at("contact_fraction").as_object()) {
                INFO(joint);
                CHECK(share.as_double() > 0.2);
                CHECK(share.as_double() < 0.8);
            }
        }
    }
}

TEST_CASE(
    "inspect --mixed: the real-like exports each read, encode and reconstruct on their own "
    "skeleton",
    "[site][inspect][real]") {
    test::TempDir out;
    std::filesystem::path data = test::data_dir() / "bvh" / "real_like";
    auto r = inspect(
        {"--data", data.string(), "--mixed", "--json", "--reconstruct", (out / "recon").string()});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    auto report = json::parse(r.out);
    REQUIRE(report.ok());
    const json::Array& files = report->as_object().at("files").as_array();
    CHECK(files.size() == 14);
    std::map<std::string, const json::Object*> by_name;
    for (const json::Value& f : files) {
        const json::Object& file = f.as_object();
        INFO(file.at("file").as_string());
        by_name[file.at("file").as_string()] = &file;
        CHECK(file.at("ok").as_bool());
        const json::Object& rec = file.at("reconstruction").as_object();
        CHECK(rec.at("joint_error_mm_max").as_double() < 1.0);
        CHECK(rec.at("root_error_cm_max").as_double() < 1.0);
        CHECK(file.at("unit_detected").as_bool());
        CHECK(file.at("up_detected").as_bool());
    }
    // What the reader decided, as a user reads it.
    CHECK(by_name.at("cmu_cgspeed.bvh")->at("unit").as_string() == "cmu");
    CHECK(by_name.at("blender_zup.bvh")->at("up").as_string() == "Z");
    CHECK(by_name.at("blender_zup.bvh")->at("height_m").as_double() > 1.0);
    CHECK(by_name.at("lafan1.bvh")->at("up").as_string() == "Y");
    CHECK_THAT(by_name.at("rokoko_extra_frame.bvh")->at("note").as_string(),
               Catch::Contains("61 frame lines where 'Frames:' declares 60 (all 61 read)"));
    CHECK_THAT(by_name.at("pymo_inches.bvh")->at("note").as_string(),
               Catch::Contains("read it with unit 'in'"));
    // Files on other skeletons than the first are reported, but add no clips to the dataset.
    CHECK_THAT(by_name.at("mixamo.bvh")->at("note").as_string(),
               Catch::Contains("own skeleton, clips not in the dataset"));
    // Keyed by the contact joints' published names: the namespace is not published.
    CHECK(by_name.at("mixamo.bvh")->at("contact_fraction").as_object().count("LeftFoot") == 1);
    // A reconstruction is written in the file's own axes: the Z-up one reads back Z up.
    motion::BvhReadInfo info;
    auto z_up = motion::read_bvh(
        by_name.at("blender_zup.bvh")->at("reconstruction").as_object().at("output").as_string(),
        {}, &info);
    REQUIRE(z_up.ok());
    CHECK(info.up == motion::UpAxis::kZ);
}

TEST_CASE("inspect --unit/--up: a forced unit and up axis are used and reported",
          "[site][inspect][real]") {
    test::TempDir dir;
    std::filesystem::copy_file(test::data_dir() / "bvh" / "real_like" / "pymo_inches.bvh",
                               dir / "walk.bvh");
    auto inches = inspect({"--data", dir.path().string(), "--unit", "in", "--json"});
    INFO(inches.err);
    REQUIRE(inches.exit_code == 0);
    auto report = json::parse(inches.out);
    REQUIRE(report.ok());
    const json::Object& file = report->as_object().at("files").as_array()[0].as_object();
    CHECK(file.at("unit").as_string() == "in");
    CHECK_FALSE(file.at("unit_detected").as_bool());
    CHECK(file.at("height_m").as_double() > 1.0);
    // No "is it inches?" note once the unit is given.
    CHECK_THAT(file.at("note").as_string(), !Catch::Contains("inches"));

    test::TempDir zdir;
    std::filesystem::copy_file(test::data_dir() / "bvh" / "real_like" / "blender_zup.bvh",
                               zdir / "walk.bvh");
    auto lying = inspect({"--data", zdir.path().string(), "--up", "y"});
    INFO(lying.out);
    REQUIRE(lying.exit_code == 0);
    // Forced Y up, the Blender figure lies on the floor: 0.46 m "tall".
    CHECK_THAT(lying.out, Catch::Matches("(.|\n)*walk.bvh +72 +24 +22 +m +Y +0\\.[0-9]+m(.|\n)*"));
}

TEST_CASE("inspect --json on a binary file still prints valid UTF-8 JSON naming the file",
          "[site][inspect][bad-input]") {
    test::TempDir dir;
    write_site(dir);
    // Bytes that are not UTF-8 where the parser quotes its input (the keyword and a joint name).
    std::string binary = std::string(
        "HIER\xff\xfe\x80\x01"
        "ARCHY\nROOT \xc0\xaf\xed\xa0\x80\n");
    for (int i = 0; i < 256; ++i) binary.push_back(static_cast<char>(255 - i));
    {
        std::ofstream out(dir / "binary.bvh", std::ios::binary);
        out << binary;
    }
    auto r = inspect({"--data", dir.path().string(), "--json"});
    CHECK(r.exit_code == 1);
    auto report = json::parse(r.out);  // refuses invalid UTF-8
    REQUIRE(report.ok());
    bool found = false;
    for (const json::Value& f : report->as_object().at("files").as_array()) {
        const json::Object& file = f.as_object();
        if (file.at("file").as_string().find("binary.bvh") == std::string::npos) continue;
        found = true;
        CHECK_FALSE(file.at("ok").as_bool());
        CHECK(file.at("error").is_string());
    }
    CHECK(found);
}

TEST_CASE("inspect: the memory bomb is refused naming the bound, the other files still inspected",
          "[site][inspect][bad-input]") {
    test::TempDir dir;
    write_site(dir);
    // Generated here, not committed: 4096 joints, 600000 frame lines (80 GB if parsed).
    REQUIRE(util::write_file_atomic(dir / "bomb.bvh", test::bvh_memory_bomb()).ok());
    auto r = inspect({"--data", dir.path().string()});
    CHECK(r.exit_code == 1);
    CHECK_THAT(r.out, Catch::Contains("bomb.bvh:") &&
                          Catch::Contains("more than 512 joints, the reader's limit max_joints"));
    CHECK_THAT(r.out, Catch::Contains("4 files, 3 ok, 1 failed; 14 clips"));
}

TEST_CASE("inspect: lists the joint names a bundle publishes, exporters' namespaces stripped",
          "[site][inspect]") {
    test::TempDir dir;
    std::filesystem::copy_file(test::data_dir() / "bvh" / "real_like" / "mixamo.bvh",
                               dir / "mixamo.bvh");
    auto r = inspect({"--data", dir.path().string(), "--json"});
    INFO(r.out << r.err);
    REQUIRE(r.exit_code == 0);
    auto report = json::parse(r.out);
    REQUIRE(report.ok());
    const auto& names = report->find("summary")->find("published_joint_names")->as_array();
    REQUIRE(names.size() == 55);
    CHECK(names[0].as_string() == "Hips");
    CHECK(names[54].as_string() == "LeftToeBase");
    for (const auto& name : names) CHECK(name.as_string().find(':') == std::string::npos);
    auto text = inspect({"--data", dir.path().string()});
    CHECK_THAT(text.out, Catch::Contains("joint names a bundle publishes (manifest layout): Hips, "
                                         "Spine, Spine1, Spine2, Neck, Head, HeadTop_End"));
}
