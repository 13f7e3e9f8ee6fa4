#include "common/motion/motion.h"

#include <catch2/catch.hpp>

#include "common/motion/bvh.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

// Largest distance between joint j at frame ta of a and frame tb of b.
double frame_error(const std::vector<Vec3>& a, int ta, const std::vector<Vec3>& b, int tb,
                   int joints) {
    double e = 0;
    for (int j = 0; j < joints; ++j) {
        e = std::max(e, norm(a[static_cast<size_t>(ta * joints + j)] -
                             b[static_cast<size_t>(tb * joints + j)]));
    }
    return e;
}

}  // namespace

TEST_CASE("motion: 120 -> 30 fps resampling keeps the poses at shared instants and between",
          "[motion][resample]") {
    sb::test::WalkOptions o;
    o.fps = 120;
    o.frames = 601;  // 5 s
    Motion m120 = sb::test::procedural_walk(o);
    // Through a real file, as a site would have it.
    sb::test::TempDir dir;
    REQUIRE(write_bvh(dir / "walk120.bvh", m120).ok());
    auto read = read_bvh(dir / "walk120.bvh");
    REQUIRE(read.ok());
    REQUIRE(read->fps == 120);
    auto m30 = resample(*read, 30);
    REQUIRE(m30.ok());
    CHECK(m30->fps == 30);
    CHECK(m30->frames() == 151);
    int j = m30->joints();
    auto p120 = forward_kinematics(*read);
    auto p30 = forward_kinematics(*m30);
    // Shared instants: 30 fps frame k is 120 fps frame 4k, exactly.
    double shared = 0;
    for (int k = 0; k < m30->frames(); ++k)
        shared = std::max(shared, frame_error(p30, k, p120, 4 * k, j));
    CHECK(shared < 1e-9);
    // Between: back up to 120 fps, slerp between 30 fps frames stays close to the original.
    auto back = resample(*m30, 120);
    REQUIRE(back.ok());
    REQUIRE(back->frames() == read->frames());
    auto pb = forward_kinematics(*back);
    double between = 0;
    for (int t = 0; t < back->frames(); ++t)
        between = std::max(between, frame_error(pb, t, p120, t, j));
    INFO("max joint error between 30 fps frames: " << between * 1000 << " mm");
    CHECK(between < 0.01);
    CHECK(between > 0);  // the in-between frames really are interpolated
}

TEST_CASE("motion: resampling at a non-integer ratio interpolates by slerp", "[motion][resample]") {
    // One joint turning at a constant 90 degrees per second about Y, sampled at 50 fps.
    Motion m;
    Joint root;
    root.name = "Root";
    root.channels = {Channel::kYrotation};
    m.skeleton.joints.push_back(root);
    m.fps = 50;
    for (int t = 0; t <= 50; ++t) {
        m.root_position.push_back({0.02 * t, 1, 0});
        m.local_rotation.push_back(quat_from_heading(radians(90) * t / 50.0));
    }
    auto r = resample(m, 30);
    REQUIRE(r.ok());
    REQUIRE(r->frames() == 31);
    for (int k = 0; k < r->frames(); ++k) {
        double time = k / 30.0;
        CHECK(angle_between(r->rotation(k, 0), quat_from_heading(radians(90) * time)) < 1e-9);
        CHECK(r->root_position[static_cast<size_t>(k)].x == Approx(time).margin(1e-12));
    }
    // A quaternion sign flip in the source must not send slerp the long way round.
    Motion flipped = m;
    for (size_t t = 1; t < flipped.local_rotation.size(); t += 2) {
        Quat& q = flipped.local_rotation[t];
        q = {-q.w, -q.x, -q.y, -q.z};
    }
    auto rf = resample(flipped, 30);
    REQUIRE(rf.ok());
    for (int k = 0; k < rf->frames(); ++k) {
        CHECK(angle_between(rf->rotation(k, 0), r->rotation(k, 0)) < 1e-9);
    }
    CHECK_FALSE(resample(m, 0).ok());
    CHECK_FALSE(resample(m, -30).ok());
}

TEST_CASE("motion: validate refuses inconsistent motions", "[motion]") {
    Motion m = sb::test::procedural_walk({});
    CHECK(m.validate().ok());
    Motion short_rotations = m;
    short_rotations.local_rotation.pop_back();
    CHECK_FALSE(short_rotations.validate().ok());
    Motion nan_root = m;
    nan_root.root_position[3].x = std::nan("");
    CHECK_THAT(nan_root.validate().message(), Catch::Contains("frame 3 is not finite"));
    Motion not_unit = m;
    not_unit.local_rotation[5] = {2, 0, 0, 0};
    CHECK_THAT(not_unit.validate().message(), Catch::Contains("not a unit quaternion"));
}
