#include "common/motion/bvh.h"

#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>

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
    for (const auto& entry : std::filesystem::directory_iterator(sb::test::data_dir() / "bvh" / "valid")) {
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
