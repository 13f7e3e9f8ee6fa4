#include "common/motion/bvh.h"

#include <catch2/catch.hpp>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "common/motion/motion_size.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

std::filesystem::path valid_file(const std::string& name) {
    return sb::test::data_dir() / "bvh" / "valid" / name;
}

double max_position_error(const Motion& a, const Motion& b) {
    auto pa = forward_kinematics(a);
    auto pb = forward_kinematics(b);
    REQUIRE(pa.size() == pb.size());
    double e = 0;
    for (size_t i = 0; i < pa.size(); ++i) e = std::max(e, norm(pa[i] - pb[i]));
    return e;
}

double max_rotation_error(const Motion& a, const Motion& b) {
    REQUIRE(a.local_rotation.size() == b.local_rotation.size());
    double e = 0;
    for (size_t i = 0; i < a.local_rotation.size(); ++i) {
        e = std::max(e, angle_between(a.local_rotation[i], b.local_rotation[i]));
    }
    return e;
}

}  // namespace

TEST_CASE("bvh: forward kinematics of a hand-computed pose", "[motion][bvh]") {
    // Hips at (1, 1, 0) turned 90 degrees about Y; thigh bent 90 degrees about X; knee offset
    // 0.5 m down. Thigh world rotation = Ry(90) Rx(90): the bone (0, -0.5, 0) goes to
    // Rx(90) -> (0, 0, -0.5), then Ry(90) -> (-0.5, 0, 0). So the knee is at (0.5, 0.9, 0).
    const char* text =
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Yrotation Xrotation Zrotation\n JOINT Thigh\n {\n  OFFSET 0 -0.1 0\n  CHANNELS 3 "
        "Xrotation Yrotation Zrotation\n  JOINT Knee\n  {\n   OFFSET 0 -0.5 0\n   CHANNELS 3 "
        "Xrotation Yrotation Zrotation\n   End Site\n   {\n    OFFSET 0 -0.4 0\n   }\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.0333333\n1 1 0 90 0 0 90 0 0 0 0 0\n";
    auto motion = parse_bvh(text, "pose.bvh");
    REQUIRE(motion.ok());
    auto p = forward_kinematics(*motion);
    REQUIRE(p.size() == 3);
    // Thigh: hips + Ry(90) (0, -0.1, 0) = (1, 0.9, 0).
    CHECK(norm(p[1] - Vec3{1, 0.9, 0}) < 1e-12);
    CHECK(norm(p[2] - Vec3{0.5, 0.9, 0}) < 1e-12);
    CHECK(motion->fps == 30);
    CHECK(motion->skeleton.file_unit_in_metres == 1.0);
}

TEST_CASE("bvh: CRLF, tabs, centimetres, ZXY order and end sites", "[motion][bvh]") {
    auto motion = read_bvh(valid_file("crlf_tabs_cm_zxy.bvh"));
    REQUIRE(motion.ok());
    const Skeleton& sk = motion->skeleton;
    CHECK(sk.size() == 9);
    CHECK(sk.file_unit_in_metres == 0.01);
    CHECK(motion->frames() == 4);
    CHECK(motion->fps == 30);
    CHECK(sk.joints[sk.find("LeftLeg")].offset.y == Approx(-0.45));
    REQUIRE(sk.joints[sk.find("LeftFoot")].end_site.has_value());
    CHECK(sk.joints[sk.find("LeftFoot")].end_site->z == Approx(0.15));
    CHECK(motion->root_position[1].y == Approx(0.955));
    // Frame 1 root: Zrotation 1, Xrotation 2, Yrotation 3 degrees, applied in that order.
    Quat expected = quat_from_euler(EulerOrder::kZXY, {radians(1), radians(2), radians(3)});
    CHECK(angle_between(motion->rotation(1, 0), expected) < 1e-12);
}

TEST_CASE("bvh: six-channel joints take their positions from the channels", "[motion][bvh]") {
    auto motion = read_bvh(valid_file("six_channels_zyx_metres.bvh"));
    REQUIRE(motion.ok());
    const Skeleton& sk = motion->skeleton;
    CHECK(sk.find("mixamorig:LeftFoot") == 2);
    // OFFSET 0 0 0 in the file: the position channels replace it.
    CHECK(norm(sk.joints[2].offset - Vec3{0, -0.8, 0}) < 1e-12);
    CHECK(motion->fps == 120);
    Quat expected = quat_from_euler(EulerOrder::kZYX, {radians(11), radians(21), radians(-29)});
    CHECK(angle_between(motion->rotation(1, 1), expected) < 1e-12);
}

TEST_CASE("bvh: a static Reference root is folded into Hips and Euler wrap-arounds are smooth",
          "[motion][bvh]") {
    auto motion = read_bvh(valid_file("reference_root_wraparound.bvh"));
    REQUIRE(motion.ok());
    const Skeleton& sk = motion->skeleton;
    REQUIRE(sk.static_roots.size() == 1);
    CHECK(sk.static_roots[0].joint.name == "Reference");
    CHECK(sk.joints[0].name == "Hips");
    CHECK(sk.size() == 4);
    // Reference: at x = 5 cm, turned 90 degrees about Y; Hips at (1, 95, 0) cm local -> world
    // x = 0.05 + 0 (Ry(90) maps x to -z), z = -0.01.
    CHECK(motion->root_position[1].x == Approx(0.05));
    CHECK(motion->root_position[1].z == Approx(-0.01));
    // 179 -> -178 degrees is a 3-degree step, not 357.
    for (int t = 1; t < motion->frames(); ++t) {
        double step = degrees(angle_between(motion->rotation(t, 0), motion->rotation(t - 1, 0)));
        CHECK(step < 11);
        CHECK(dot(motion->rotation(t, 0), motion->rotation(t - 1, 0)) > 0);
    }
}

TEST_CASE("bvh: write -> read round trip of every valid file", "[motion][bvh]") {
    sb::test::TempDir dir;
    for (const auto& entry :
         std::filesystem::directory_iterator(sb::test::data_dir() / "bvh" / "valid")) {
        INFO(entry.path().filename().string());
        auto motion = read_bvh(entry.path());
        REQUIRE(motion.ok());
        auto out = dir / entry.path().filename().string();
        REQUIRE(write_bvh(out, *motion).ok());
        auto again = read_bvh(out);
        REQUIRE(again.ok());
        CHECK(again->skeleton.joints.size() == motion->skeleton.joints.size());
        CHECK(again->skeleton.file_unit_in_metres == motion->skeleton.file_unit_in_metres);
        CHECK(again->skeleton.static_roots.size() == motion->skeleton.static_roots.size());
        CHECK(again->fps == motion->fps);
        // 6 decimals: 1e-6 degree and 1e-6 file units.
        CHECK(max_rotation_error(*motion, *again) < radians(2e-6));
        CHECK(max_position_error(*motion, *again) < 1e-6);
    }
}

TEST_CASE("bvh: every broken file gives its expected file:line error", "[motion][bvh][bad-input]") {
    std::filesystem::path dir = sb::test::data_dir() / "bvh" / "broken";
    std::ifstream list(dir / "expected.txt");
    REQUIRE(list);
    std::map<std::string, std::string> expected;
    std::string line;
    while (std::getline(list, line)) {
        if (line.empty() || line[0] == '#') continue;
        size_t tab = line.find('\t');
        REQUIRE(tab != std::string::npos);
        expected[line.substr(0, tab)] = line.substr(tab + 1);
    }
    int checked = 0;
    for (const auto& entry : std::filesystem::directory_iterator(dir)) {
        if (entry.path().extension() != ".bvh") continue;
        std::string name = entry.path().filename().string();
        INFO(name);
        // A broken file without an expectation is a test that checks nothing.
        REQUIRE(expected.count(name) == 1);
        auto motion = read_bvh(entry.path());
        REQUIRE_FALSE(motion.ok());
        CHECK(motion.status().code() == sb::StatusCode::kInvalidArgument);
        const std::string& message = motion.status().message();
        CHECK_THAT(message, Catch::Contains(expected[name]));
        // Every error names the file.
        CHECK_THAT(message, Catch::StartsWith(entry.path().string()));
        // The in-memory parser says the same.
        std::ifstream in(entry.path(), std::ios::binary);
        std::stringstream text;
        text << in.rdbuf();
        auto parsed = parse_bvh(text.str(), entry.path().string());
        REQUIRE_FALSE(parsed.ok());
        CHECK(parsed.status().message() == message);
        ++checked;
    }
    CHECK(checked == static_cast<int>(expected.size()));
}

TEST_CASE("bvh: size limits refuse huge input before reading it", "[motion][bvh][bad-input]") {
    sb::test::TempDir dir;
    // A sparse 2 GiB file: refused from its size, no time or memory spent on it.
    auto huge = dir / "huge.bvh";
    {
        std::ofstream out(huge, std::ios::binary);
        out << "HIERARCHY\n";
    }
    std::filesystem::resize_file(huge, uint64_t{2} << 30);
    auto motion = read_bvh(huge);
    REQUIRE_FALSE(motion.ok());
    CHECK_THAT(motion.status().message(),
               Catch::Contains("2.0 GiB is more than the 1.0 GiB limit for a BVH file"));

    // A line without end: refused at the line cap, with the line number.
    std::string long_line = "HIERARCHY\nROOT " + std::string(size_t{5} << 20, 'x') + "\n";
    auto parsed = parse_bvh(long_line, "long.bvh");
    REQUIRE_FALSE(parsed.ok());
    CHECK_THAT(parsed.status().message(),
               Catch::Contains("long.bvh:2: line is longer than 4.0 MiB"));
    std::filesystem::path long_file = dir / "long.bvh";
    {
        std::ofstream out(long_file, std::ios::binary);
        out << long_line;
    }
    auto read = read_bvh(long_file);
    REQUIRE_FALSE(read.ok());
    CHECK_THAT(read.status().message(), Catch::Contains(":2: line is longer than 4.0 MiB"));

    // Too many joints.
    std::string many = "HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 0\n";
    for (int i = 1; i <= 5000; ++i)
        many += "JOINT j" + std::to_string(i) + "\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n";
    many += "}\nMOTION\nFrames: 1\nFrame Time: 0.03\n\n";
    auto big = parse_bvh(many, "many.bvh");
    REQUIRE_FALSE(big.ok());
    CHECK_THAT(
        big.status().message(),
        Catch::Contains("many.bvh:2561: more than 512 joints, the reader's limit max_joints"));

    // The declared frame count is never trusted for memory: a huge count is refused by the
    // bound, one within it with one frame line is a quick truncation error, not an allocation.
    std::string lying =
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\n"
        "Frames: 9000000000000000000\nFrame Time: 0.03\n1\n";
    auto lie = parse_bvh(lying, "lying.bvh");
    REQUIRE_FALSE(lie.ok());
    CHECK_THAT(lie.status().message(),
               Catch::Contains("lying.bvh:8: 'Frames: 9000000000000000000' is more than 216000 "
                               "frames, the reader's limit max_frame_lines"));
    std::string short_lie = lying;
    short_lie.replace(short_lie.find("9000000000000000000"), 19, "200000");
    CHECK_THAT(parse_bvh(short_lie, "lying.bvh").status().message(),
               Catch::Contains("file ends after 1 of the 200000 frames"));
}

TEST_CASE("bvh: a deep chain of joints parses without recursion", "[motion][bvh][bad-input]") {
    std::string text =
        "HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
    int depth = 3000;
    for (int i = 1; i < depth; ++i) {
        text += "JOINT j" + std::to_string(i) +
                "\n{\nOFFSET 0 0.001 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n";
    }
    for (int i = 0; i < depth; ++i) text += "}\n";
    text += "MOTION\nFrames: 1\nFrame Time: 0.0333333\n";
    for (int i = 0; i < depth; ++i) text += "0 1 0 ";
    text += "\n";
    // Beyond max_joints (real rigs are not this deep): raised for the test.
    BvhReadOptions options;
    options.max_joints = depth;
    auto motion = parse_bvh(text, "deep.bvh", options);
    REQUIRE(motion.ok());
    CHECK(motion->joints() == depth);
    // 3 m chain: metres.
    CHECK(motion->skeleton.file_unit_in_metres == 1.0);
    auto text_out = format_bvh(*motion);
    REQUIRE(text_out.ok());
    auto again = parse_bvh(*text_out, "deep-again.bvh", options);
    REQUIRE(again.ok());
    CHECK(max_position_error(*motion, *again) < 1e-5);
}

TEST_CASE("bvh: units are detected and can be forced", "[motion][bvh]") {
    auto file = [](double scale) {
        char buffer[512];
        std::snprintf(
            buffer, sizeof(buffer),
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
            "JOINT Head\n{\nOFFSET 0 %g 0\nCHANNELS 0\nEnd Site\n{\nOFFSET 0 %g 0\n}\n}\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.04\n0 %g 0\n",
            0.7 * scale, 0.2 * scale, 0.95 * scale);
        return std::string(buffer);
    };
    struct Case {
        double scale;
        double unit;
    };
    for (Case c : {Case{1, 1.0}, Case{100, 0.01}, Case{1000, 0.001}}) {
        auto motion = parse_bvh(file(c.scale), "unit.bvh");
        REQUIRE(motion.ok());
        CHECK(motion->skeleton.file_unit_in_metres == c.unit);
        CHECK(motion->root_position[0].y == Approx(0.95));
        CHECK(motion->skeleton.joints[1].offset.y == Approx(0.7));
        CHECK(motion->fps == 25);
    }
    BvhReadOptions metres;
    metres.unit = LengthUnit::kMetres;
    auto forced = parse_bvh(file(100), "unit.bvh", metres);
    REQUIRE(forced.ok());
    CHECK(forced->root_position[0].y == Approx(95));

    // The CMU database's unit (cgspeed conversions: a person 25-35 units tall) by its size.
    BvhReadInfo info;
    auto cmu = parse_bvh(file(1 / kCmuUnitInMetres), "cmu.bvh", {}, &info);
    REQUIRE(cmu.ok());
    CHECK(info.unit == LengthUnit::kCmu);
    CHECK(info.unit_detected);
    CHECK(cmu->skeleton.file_unit_in_metres == Approx(0.056444).epsilon(1e-5));
    CHECK(cmu->root_position[0].y == Approx(0.95));
    // Inches cannot be told from centimetres by size; forced, they read right. (An adult: the
    // figure above is 0.9 m tall.)
    const double adult = 1.7 / 0.9;
    BvhReadOptions inches;
    inches.unit = LengthUnit::kInches;
    BvhReadInfo forced_info;
    auto inch = parse_bvh(file(adult / 0.0254), "inch.bvh", inches, &forced_info);
    REQUIRE(inch.ok());
    CHECK(forced_info.unit == LengthUnit::kInches);
    CHECK_FALSE(forced_info.unit_detected);
    CHECK(inch->root_position[0].y == Approx(0.95 * adult));
    CHECK(forced_info.notes.empty());
    // Unforced, the same file reads as a 0.67 m child in centimetres, and the reader says so.
    BvhReadInfo guessed;
    auto child = parse_bvh(file(adult / 0.0254), "inch.bvh", {}, &guessed);
    REQUIRE(child.ok());
    CHECK(guessed.unit == LengthUnit::kCentimetres);
    REQUIRE(guessed.notes.size() == 1);
    CHECK_THAT(guessed.notes[0],
               Catch::Contains("read as centimetres, the figure is 0.67 m tall: if "
                               "the file is in inches (1.70 m), read it with unit 'in'"));
}

TEST_CASE("bvh: length units and up axes are named for the command line", "[motion][bvh]") {
    CHECK(parse_length_unit("CM").value() == LengthUnit::kCentimetres);
    CHECK(parse_length_unit("inches").value() == LengthUnit::kInches);
    CHECK(parse_length_unit("cmu").value() == LengthUnit::kCmu);
    CHECK(parse_length_unit("auto").value() == LengthUnit::kAuto);
    auto bad = parse_length_unit("feet");
    REQUIRE_FALSE(bad.ok());
    CHECK_THAT(bad.status().message(),
               Catch::Contains("'feet' is not one of auto, m, cm, mm, in, cmu"));
    for (LengthUnit u : {LengthUnit::kMetres, LengthUnit::kCentimetres, LengthUnit::kMillimetres,
                         LengthUnit::kInches, LengthUnit::kCmu}) {
        CHECK(parse_length_unit(length_unit_name(u)).value() == u);
        CHECK(length_unit_from_metres(metres_per_unit(u)) == u);
    }
    CHECK(parse_up_axis("z").value() == UpAxis::kZ);
    CHECK(parse_up_axis("+Y").value() == UpAxis::kY);
    CHECK(parse_up_axis("-y").value() == UpAxis::kMinusY);
    auto no_axis = parse_up_axis("w");
    REQUIRE_FALSE(no_axis.ok());
    CHECK_THAT(no_axis.status().message(),
               Catch::Contains("'w' is not one of auto, y, z, -y, -z, x, -x"));
    // Each rotation takes its axis to +Y.
    for (UpAxis up :
         {UpAxis::kY, UpAxis::kZ, UpAxis::kMinusY, UpAxis::kMinusZ, UpAxis::kX, UpAxis::kMinusX}) {
        INFO(up_axis_name(up));
        CHECK(parse_up_axis(up_axis_name(up)).value() == up);
        std::string name(up_axis_name(up));
        Vec3 axis = axis_vector(name.back() == 'X'   ? Axis::kX
                                : name.back() == 'Y' ? Axis::kY
                                                     : Axis::kZ);
        if (name[0] == '-') axis = -axis;
        CHECK(norm(rotate(rotation_to_y_up(up), axis) - Vec3{0, 1, 0}) < 1e-12);
    }
}

TEST_CASE("bvh: more frame lines than 'Frames:' declares are all read, with a note",
          "[motion][bvh]") {
    // Rokoko Studio writes one frame line more than it declares.
    BvhReadInfo info;
    auto motion = read_bvh(valid_file("extra_frame_line.bvh"), {}, &info);
    REQUIRE(motion.ok());
    CHECK(motion->frames() == 2);
    CHECK(info.frames_declared == 1);
    // (The second note: this test figure is 1 m tall, a child or inches.)
    REQUIRE_FALSE(info.notes.empty());
    CHECK(info.notes[0] == "2 frame lines where 'Frames:' declares 1 (all 2 read)");
    // Each extra line is a frame like the others: a short one is still an error.
    std::ifstream in(valid_file("extra_frame_line.bvh"), std::ios::binary);
    std::stringstream text;
    text << in.rdbuf();
    auto cut = parse_bvh(text.str() + "0 95 0 0 0\n", "extra.bvh");
    REQUIRE_FALSE(cut.ok());
    CHECK_THAT(cut.status().message(),
               Catch::Contains("extra.bvh:40: expected 18 channel values, found 5"));
}

namespace {

// A walk written in another world: the same motion with the file's up axis `up`.
std::string walk_with_up(UpAxis up) {
    Motion walk = sb::test::procedural_walk();
    walk.skeleton.file_up = up;
    auto text = format_bvh(walk);
    REQUIRE(text.ok());
    return *text;
}

}  // namespace

TEST_CASE("bvh: Z-up and upside-down files are found and read into a Y-up world", "[motion][bvh]") {
    Motion walk = sb::test::procedural_walk();
    std::vector<Vec3> expected = forward_kinematics(walk);
    for (UpAxis up : {UpAxis::kZ, UpAxis::kMinusY, UpAxis::kX, UpAxis::kY}) {
        INFO(up_axis_name(up));
        std::string text = walk_with_up(up);
        BvhReadInfo info;
        auto motion = parse_bvh(text, "walk.bvh", {}, &info);
        REQUIRE(motion.ok());
        CHECK(info.up == up);
        CHECK(info.up_detected);
        CHECK(motion->skeleton.file_up == up);
        // The same figure in the same Y-up world, whatever the file's axes.
        std::vector<Vec3> p = forward_kinematics(*motion);
        double error = 0;
        for (size_t i = 0; i < p.size(); ++i) error = std::max(error, norm(p[i] - expected[i]));
        CHECK(error < 1e-5);
        // Written back in the file's own axes: read again, the same up axis and figure.
        auto again = format_bvh(*motion);
        REQUIRE(again.ok());
        BvhReadInfo again_info;
        auto reread = parse_bvh(*again, "again.bvh", {}, &again_info);
        REQUIRE(reread.ok());
        CHECK(again_info.up == up);
        std::vector<Vec3> q = forward_kinematics(*reread);
        double again_error = 0;
        for (size_t i = 0; i < q.size(); ++i)
            again_error = std::max(again_error, norm(q[i] - expected[i]));
        CHECK(again_error < 1e-5);
    }
    // Forced, the axis is taken as given: a Z-up file read as Y up lies on its back.
    BvhReadOptions y_up;
    y_up.up = UpAxis::kY;
    auto lying = parse_bvh(walk_with_up(UpAxis::kZ), "walk.bvh", y_up);
    REQUIRE(lying.ok());
    std::vector<Vec3> p = forward_kinematics_frame(*lying, 0);
    Vec3 head = p[static_cast<size_t>(lying->skeleton.find("Head"))] - p[0];
    CHECK(head.z > 0.5);
    CHECK(std::fabs(head.y) < 0.2);
}

TEST_CASE("bvh: without head or feet names the file is taken as Y up", "[motion][bvh]") {
    // A chain lying along +Z: no joint says where up is, so nothing is turned.
    const char* text =
        "HIERARCHY\nROOT base\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
        "Xrotation Yrotation\nJOINT link\n{\nOFFSET 0 0 1\nCHANNELS 3 Zrotation Xrotation "
        "Yrotation\n"
        "End Site\n{\nOFFSET 0 0 1\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 0 0 0 0 0 "
        "0\n";
    BvhReadInfo info;
    auto motion = parse_bvh(text, "arm.bvh", {}, &info);
    REQUIRE(motion.ok());
    CHECK(info.up == UpAxis::kY);
    CHECK(motion->skeleton.file_up == UpAxis::kY);
}

TEST_CASE("bvh: the writer adds channels a motion needs and keeps those it does not",
          "[motion][bvh]") {
    // Root without position channels and a knee with only Xrotation.
    const char* text =
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "JOINT Knee\n{\nOFFSET 0 -0.5 0\nCHANNELS 1 Xrotation\nEnd Site\n{\nOFFSET 0 -0.5 "
        "0\n}\n}\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.0333333\n0 0 0 10\n0 0 0 20\n";
    auto motion = parse_bvh(text, "knee.bvh");
    REQUIRE(motion.ok());
    CHECK(motion->root_position[1].y == Approx(1.0));
    auto kept = format_bvh(*motion);
    REQUIRE(kept.ok());
    CHECK_THAT(*kept, Catch::Contains("CHANNELS 1 Xrotation\n"));
    CHECK_THAT(*kept, Catch::Contains("CHANNELS 3 Zrotation Xrotation Yrotation\n"));
    // Now the root moves and the knee twists about Y: both need more channels.
    Motion edited = *motion;
    edited.root_position[1] = {0.5, 1.1, 0.2};
    edited.local_rotation[3] = quat_from_euler(EulerOrder::kXYZ, {0.3, 0.2, 0});
    auto written = format_bvh(edited);
    REQUIRE(written.ok());
    CHECK_THAT(*written,
               Catch::Contains(
                   "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"));
    CHECK_THAT(*written, Catch::Contains("CHANNELS 3 Xrotation Zrotation Yrotation\n"));
    auto again = parse_bvh(*written, "edited.bvh");
    REQUIRE(again.ok());
    CHECK(max_rotation_error(edited, *again) < radians(2e-6));
    CHECK(max_position_error(edited, *again) < 1e-6);
}

TEST_CASE("bvh: written angles are continuous across frames (no 360-degree jumps)",
          "[motion][bvh]") {
    auto motion = read_bvh(valid_file("reference_root_wraparound.bvh"));
    REQUIRE(motion.ok());
    auto text = format_bvh(*motion);
    REQUIRE(text.ok());
    // The Hips Y rotation went 170, 179, -178, -170 in the file: written as 170, 179, 182, 190.
    std::istringstream lines(*text);
    std::string line;
    while (std::getline(lines, line) && line.rfind("Frame Time", 0) != 0) {
    }
    std::vector<double> hips_yaw;
    while (std::getline(lines, line)) {
        std::istringstream values(line);
        std::vector<double> v;
        double x = 0;
        while (values >> x) v.push_back(x);
        REQUIRE(v.size() == 21);
        hips_yaw.push_back(v[11]);  // Reference 6, then Hips X Y Z position, Z X Y rotation
    }
    REQUIRE(hips_yaw.size() == 4);
    CHECK(hips_yaw[0] == Approx(170).margin(1e-5));
    CHECK(hips_yaw[1] == Approx(179).margin(1e-5));
    CHECK(hips_yaw[2] == Approx(182).margin(1e-5));
    CHECK(hips_yaw[3] == Approx(190).margin(1e-5));
}

TEST_CASE("bvh: per-frame positions of a non-root joint are kept when they change",
          "[motion][bvh]") {
    // A spine that stretches: its position channels go 0.30, 0.35, 0.40 m.
    const char* text =
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
        "Xrotation Yrotation\nJOINT Chest\n{\nOFFSET 0 0.3 0\nCHANNELS 6 Xposition Yposition "
        "Zposition Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 0.2 0\n}\n}\n}\nMOTION\n"
        "Frames: 3\nFrame Time: 0.0333333\n0 1 0 0 0 0 0 0.30 0 0 0 0\n0 1 0 0 0 90 0 0.35 0 0 0 "
        "0\n"
        "0 1 0 0 0 0 0 0.40 0 0 0 0\n";
    auto motion = parse_bvh(text, "stretch.bvh");
    REQUIRE(motion.ok());
    REQUIRE(motion->local_translation.size() == 6);
    CHECK(motion->skeleton.joints[1].offset.y == Approx(0.30));
    auto p = forward_kinematics(*motion);
    CHECK(p[3].y == Approx(1.35));
    CHECK(p[5].y == Approx(1.40));
    auto written = format_bvh(*motion);
    REQUIRE(written.ok());
    auto again = parse_bvh(*written, "again.bvh");
    REQUIRE(again.ok());
    CHECK(max_position_error(*motion, *again) < 1e-6);
    // Constant position channels (the usual "every joint has 6 channels" export) leave no
    // per-frame translations behind.
    auto constant = read_bvh(valid_file("six_channels_zyx_metres.bvh"));
    REQUIRE(constant.ok());
    CHECK(constant->local_translation.empty());
}

TEST_CASE("bvh: the writer refuses a skeleton that is not in depth-first order", "[motion][bvh]") {
    Motion m;
    for (auto [name, parent] : {std::pair<const char*, int>{"Hips", -1},
                                {"LeftUpLeg", 0},
                                {"RightUpLeg", 0},
                                {"LeftLeg", 1}}) {
        Joint j;
        j.name = name;
        j.parent = parent;
        j.offset = {0, -0.4, 0};
        m.skeleton.joints.push_back(j);
    }
    m.root_position = {{0, 1, 0}};
    m.local_rotation.assign(4, Quat::identity());
    auto written = format_bvh(m);
    REQUIRE_FALSE(written.ok());
    CHECK_THAT(written.status().message(),
               Catch::Contains(
                   "joint 'LeftLeg' is not in depth-first order after its parent 'LeftUpLeg'"));
}

TEST_CASE("bvh: the writer formats any finite value (found by fuzzing)",
          "[motion][bvh][bad-input]") {
    // A motion built in code (say, a diverged model output) may hold huge values; %.6f of them
    // is hundreds of characters.
    Motion m;
    Joint root;
    root.name = "Hips";
    root.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition};
    m.skeleton.joints.push_back(root);
    m.root_position = {{1e300, -1e300, 1e100}};
    m.local_rotation = {Quat::identity()};
    auto text = format_bvh(m);
    REQUIRE(text.ok());
    std::string data = text->substr(text->rfind("Frame Time"));
    data = data.substr(data.find('\n') + 1);
    std::istringstream values(data);
    double x = 0, y = 0, z = 0;
    values >> x >> y >> z;
    CHECK(x == Approx(1e300));
    CHECK(y == Approx(-1e300));
    CHECK(z == Approx(1e100));
    // The reader refuses such values in a file.
    auto back = parse_bvh(*text, "huge.bvh");
    REQUIRE_FALSE(back.ok());
    CHECK_THAT(back.status().message(), Catch::Contains("huge.bvh:10: value 1"));
    CHECK_THAT(back.status().message(), Catch::Contains("is implausibly large"));
}

TEST_CASE("bvh: the header reader agrees with the parser on every valid and broken file",
          "[motion][bvh][header]") {
    int valid = 0;
    for (const char* kind : {"valid", "broken"}) {
        for (const auto& entry :
             std::filesystem::directory_iterator(sb::test::data_dir() / "bvh" / kind)) {
            if (entry.path().extension() != ".bvh") continue;
            INFO(entry.path().filename().string());
            std::ifstream in(entry.path(), std::ios::binary);
            std::stringstream text;
            text << in.rdbuf();
            auto header = sb::motion::read_bvh_header(text.str(), "f.bvh");
            auto parsed = parse_bvh(text.str(), "f.bvh");
            if (parsed.ok()) {
                // What the parser read, without parsing a frame line.
                REQUIRE(header.ok());
                CHECK(header->frame_lines == parsed->frames());
                CHECK(header->fps == parsed->fps);
                CHECK(header->seconds() == Approx(parsed->frames() / parsed->fps));
                ++valid;
            } else if (!header.ok()) {
                // A header error is the parser's error, word for word.
                CHECK(header.status().message() == parsed.status().message());
            }
            // (A file broken only in a frame line has a good header.)
        }
    }
    CHECK(valid >= 4);
}

TEST_CASE("bvh: the header reader counts frame lines without parsing them",
          "[motion][bvh][header]") {
    const std::string head =
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 3\nFrame Time: 0.025\n";
    // Blank lines are not frames; the lines are not looked into.
    auto header = sb::motion::read_bvh_header(head + "x\n\n  \ny\r\nz", "f.bvh");
    REQUIRE(header.ok());
    CHECK(header->frame_lines == 3);
    CHECK(header->frames_declared == 3);
    CHECK(header->channels == 3);
    CHECK(header->fps == 40.0);
    CHECK(header->seconds() == Approx(0.075));
    // Fewer lines than declared: the parser's "truncated" error.
    auto truncated = sb::motion::read_bvh_header(head + "x\n", "f.bvh");
    REQUIRE_FALSE(truncated.ok());
    CHECK_THAT(truncated.status().message(), Catch::Contains("of the 3 frames"));
}

TEST_CASE("motion: resampled_frame_count is the frame count resample produces",
          "[motion][resample]") {
    for (int frames : {1, 2, 7, 120, 121, 1000}) {
        for (double fps_in : {24.0, 30.0, 40.0, 120.0, 29.97}) {
            sb::test::WalkOptions walk;
            walk.frames = frames;
            walk.fps = fps_in;
            sb::motion::Motion m = sb::test::procedural_walk(walk);
            for (double fps_out : {30.0, 60.0, 25.0}) {
                INFO(frames << " frames at " << fps_in << " -> " << fps_out);
                auto r = resample(m, fps_out);
                REQUIRE(r.ok());
                CHECK(sb::motion::resampled_frame_count(frames, fps_in, fps_out) == r->frames());
            }
        }
    }
}

TEST_CASE("bvh: the memory bomb is refused by its joint count before any frame line",
          "[motion][bvh][bounds]") {
    // 4096 joints, 600000 frame lines: 80 GB of rotations if parsed.
    const std::string bomb = sb::test::bvh_memory_bomb();
    auto parsed = parse_bvh(bomb, "bomb.bvh");
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == sb::StatusCode::kInvalidArgument);
    CHECK_THAT(parsed.status().message(), Catch::StartsWith("bomb.bvh:"));
    CHECK_THAT(parsed.status().message(),
               Catch::Contains("more than 512 joints, the reader's limit max_joints"));
    auto header = read_bvh_header(bomb, "bomb.bvh");
    REQUIRE_FALSE(header.ok());
    CHECK(header.status().message() == parsed.status().message());
}

TEST_CASE("bvh: frame lines and joints x frame lines are bounded, declared or not",
          "[motion][bvh][bounds]") {
    auto refused = [](const std::string& text, const std::string& bound) {
        for (bool header_only : {false, true}) {
            INFO((header_only ? "read_bvh_header" : "parse_bvh"));
            sb::Status status = header_only ? read_bvh_header(text, "f.bvh").status()
                                            : parse_bvh(text, "f.bvh").status();
            REQUIRE_FALSE(status.ok());
            CHECK(status.code() == sb::StatusCode::kInvalidArgument);
            CHECK_THAT(status.message(), Catch::Contains(bound));
        }
    };
    // The bomb's shape within max_joints: its declared 600000 frames pass max_frame_lines.
    refused(sb::test::bvh_memory_bomb(/*joints=*/400),
            "is more than 216000 frames, the reader's limit max_frame_lines");
    // 200 joints x 30000 frames = 6 M joint-frames.
    refused(sb::test::bvh_memory_bomb(200, 30000),
            "200 joints x 'Frames: 30000' is more than 4000000 joint-frames, the reader's limit "
            "max_joint_frames");
    // A count that understates the lines is no way round: the lines are counted as they come.
    refused(sb::test::bvh_memory_bomb(1, 216001, /*declared=*/1),
            "more than 216000 frame lines (the reader's limit max_frame_lines)");
    refused(sb::test::bvh_memory_bomb(200, 30000, /*declared=*/1),
            "200 joints x 20001 frame lines is more than 4000000 joint-frames");

    // At the bounds the file is read.
    auto at_frames = parse_bvh(sb::test::bvh_memory_bomb(1, 216000), "f.bvh");
    REQUIRE(at_frames.ok());
    CHECK(at_frames->frames() == 216000);
    auto at_product = read_bvh_header(sb::test::bvh_memory_bomb(200, 20000), "f.bvh");
    REQUIRE(at_product.ok());
    CHECK(at_product->frame_lines == 20000);
    CHECK(at_product->joints == 200);

    // The options lower (or raise) them.
    BvhReadOptions small;
    small.max_frame_lines = 10;
    auto lowered = parse_bvh(sb::test::bvh_memory_bomb(2, 11), "f.bvh", small);
    REQUIRE_FALSE(lowered.ok());
    CHECK_THAT(lowered.status().message(), Catch::Contains("more than 10 frames"));
    small.max_frame_lines = 216000;
    small.max_joint_frames = 21;
    CHECK_THAT(parse_bvh(sb::test::bvh_memory_bomb(2, 11), "f.bvh", small).status().message(),
               Catch::Contains("2 joints x 'Frames: 11' is more than 21 joint-frames"));
}

TEST_CASE("bvh: a read stops when its interruption says so, keeping the caller's code",
          "[motion][bvh][bounds]") {
    const std::string text = sb::test::bvh_memory_bomb(2, 20000);
    int calls = 0;
    BvhReadOptions options;
    options.interrupted = [&]() -> sb::Status {
        return ++calls < 3 ? sb::Status{} : sb::Status::timeout("the deadline passed");
    };
    auto parsed = parse_bvh(text, "f.bvh", options);
    REQUIRE_FALSE(parsed.ok());
    CHECK(parsed.status().code() == sb::StatusCode::kTimeout);
    CHECK_THAT(parsed.status().message(),
               Catch::StartsWith("f.bvh: stopped after 12288 lines: the deadline passed"));
    CHECK(calls == 3);

    calls = 0;
    options.interrupted = [&]() -> sb::Status {
        ++calls;
        return sb::Status::cancelled("the client disconnected");
    };
    auto header = read_bvh_header(text, "f.bvh", options);
    REQUIRE_FALSE(header.ok());
    CHECK(header.status().code() == sb::StatusCode::kCancelled);
    CHECK(calls == 1);

    sb::test::TempDir dir;
    {
        std::ofstream out(dir / "long.bvh", std::ios::binary);
        out << text;
    }
    CHECK(read_bvh(dir / "long.bvh", options).status().code() == sb::StatusCode::kCancelled);
    CHECK(read_bvh_header(dir / "long.bvh", options).status().code() == sb::StatusCode::kCancelled);
    // Never interrupted: the whole file.
    options.interrupted = [] { return sb::Status{}; };
    auto whole = read_bvh_header(dir / "long.bvh", options);
    REQUIRE(whole.ok());
    CHECK(whole->frame_lines == 20000);
}

TEST_CASE("bvh: a header is checked against a model's skeleton before its frames are parsed",
          "[motion][bvh][header]") {
    // A file with a constant "Reference" root above Hips: the parser folds it, the header has it.
    std::ifstream in(valid_file("reference_root_wraparound.bvh"), std::ios::binary);
    std::stringstream text;
    text << in.rdbuf();
    auto motion = parse_bvh(text.str(), "ref.bvh");
    REQUIRE(motion.ok());
    REQUIRE(motion->skeleton.static_roots.size() == 1);
    auto header = read_bvh_header(text.str(), "ref.bvh");
    REQUIRE(header.ok());
    REQUIRE(header->joints == motion->joints() + 1);
    CHECK(header->joint_names.front() == "Reference");
    CHECK(header->joint_parents.front() == -1);
    CHECK(check_header_skeleton(*header, motion->skeleton, "model 'walk' v1").ok());

    // Another rig: named, with the model.
    auto other = read_bvh(sb::test::data_dir() / "bvh" / "real_like" / "lafan1.bvh");
    REQUIRE(other.ok());
    sb::Status differs = check_header_skeleton(*header, other->skeleton, "model 'walk' v1");
    REQUIRE_FALSE(differs.ok());
    CHECK(differs.code() == sb::StatusCode::kInvalidArgument);
    CHECK_THAT(differs.message(), Catch::Contains("model 'walk' v1 22"));
    // Same count, other names or parents.
    Skeleton renamed = motion->skeleton;
    renamed.joints[1].name = "LeftAnkle";
    CHECK_THAT(check_header_skeleton(*header, renamed, "model 'walk' v1").message(),
               Catch::Contains("joint 1 of the motion is 'LeftFoot', of model 'walk' v1 "
                               "'LeftAnkle'"));
    Skeleton reparented = motion->skeleton;
    reparented.joints[3].parent = 2;
    CHECK_THAT(check_header_skeleton(*header, reparented, "m").message(),
               Catch::Contains("joint 'Head' of the motion has parent 'Hips', in m 'RightFoot'"));
    // The bomb against a small rig: refused on its joint count alone.
    auto bomb = read_bvh_header(sb::test::bvh_memory_bomb(300, 100), "bomb.bvh");
    REQUIRE(bomb.ok());
    CHECK_THAT(check_header_skeleton(*bomb, motion->skeleton, "m").message(),
               Catch::Contains("the motion has 300 joints, m 4"));
}

TEST_CASE("bvh: docs/security.md lists every bound of the reader with its default",
          "[motion][bvh][docs]") {
    std::ifstream in(std::filesystem::path(SB_SOURCE_DIR) / "docs" / "security.md");
    std::stringstream text;
    text << in.rdbuf();
    REQUIRE_FALSE(text.str().empty());
    // 216000 as the table writes it: 216,000.
    auto grouped = [](int64_t value) {
        std::string digits = std::to_string(value), out;
        for (size_t i = 0; i < digits.size(); ++i) {
            if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
            out += digits[i];
        }
        return out;
    };
    REQUIRE(bvh_limits::kMaxBytes % (uint64_t{1} << 30) == 0);
    REQUIRE(bvh_limits::kMaxLineBytes % (size_t{1} << 20) == 0);
    const std::vector<std::pair<std::string, std::string>> bounds = {
        {"(`max_joints`)", std::to_string(bvh_limits::kMaxJoints)},
        {"(`max_frame_lines`)", grouped(bvh_limits::kMaxFrameLines)},
        {"(`max_joint_frames`)", grouped(bvh_limits::kMaxJointFrames)},
        {"(`max_bytes`, `max_line_bytes`)", std::to_string(bvh_limits::kMaxBytes >> 30) + " GiB, " +
                                                std::to_string(bvh_limits::kMaxLineBytes >> 20) +
                                                " MiB"},
        {"(`BvhReadOptions::interrupted`)",
         "asked every " + grouped(bvh_limits::kInterruptLines) + " lines"},
        {"(`kMaxJointNameBytes`)", std::to_string(bvh_limits::kMaxJointNameBytes) + " bytes"},
    };
    for (const auto& [key, value] : bounds) {
        INFO(key);
        std::istringstream lines(text.str());
        std::string line, row;
        while (std::getline(lines, line)) {
            if (line.rfind("| ", 0) == 0 && line.find(key) != std::string::npos) row = line;
        }
        REQUIRE_FALSE(row.empty());
        // The second column is the default.
        const size_t start = row.find(" | ") + 3;
        CHECK_THAT(row.substr(start, row.find(" |", start) - start), Catch::StartsWith(value));
    }
}
