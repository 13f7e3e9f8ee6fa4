#include "common/motion/rotation.h"

#include <catch2/catch.hpp>
#include <random>

using namespace sb::motion;

namespace {

constexpr EulerOrder kOrders[] = {EulerOrder::kXYZ, EulerOrder::kXZY, EulerOrder::kYXZ,
                                  EulerOrder::kYZX, EulerOrder::kZXY, EulerOrder::kZYX};

Quat random_quat(std::mt19937& rng) {
    std::normal_distribution<double> n(0, 1);
    return normalized(Quat{n(rng), n(rng), n(rng), n(rng)});
}

Mat3 axis_matrix(Axis axis, double a) {
    double c = std::cos(a), s = std::sin(a);
    Mat3 r;
    switch (axis) {
        case Axis::kX:
            r.m = {1, 0, 0, 0, c, -s, 0, s, c};
            break;
        case Axis::kY:
            r.m = {c, 0, s, 0, 1, 0, -s, 0, c};
            break;
        case Axis::kZ:
            r.m = {c, -s, 0, s, c, 0, 0, 0, 1};
            break;
    }
    return r;
}

double max_abs_diff(const Mat3& a, const Mat3& b) {
    double d = 0;
    for (size_t i = 0; i < 9; ++i) d = std::max(d, std::fabs(a.m[i] - b.m[i]));
    return d;
}

}  // namespace

TEST_CASE("rotation: euler angles compose intrinsically in the listed order",
          "[motion][rotation]") {
    // BVH "Zrotation Xrotation Yrotation" means R = Rz(a) Rx(b) Ry(c), built here by hand.
    std::array<double, 3> angles = {0.3, -0.7, 1.1};
    for (EulerOrder order : kOrders) {
        auto axes = euler_axes(order);
        Mat3 expected = axis_matrix(axes[0], angles[0]) * axis_matrix(axes[1], angles[1]) *
                        axis_matrix(axes[2], angles[2]);
        INFO(euler_order_name(order));
        CHECK(max_abs_diff(matrix_from_euler(order, angles), expected) < 1e-12);
    }
}

TEST_CASE("rotation: quaternion -> euler -> quaternion is the same rotation in every order",
          "[motion][rotation]") {
    std::mt19937 rng(7);
    for (EulerOrder order : kOrders) {
        for (int i = 0; i < 500; ++i) {
            Quat q = random_quat(rng);
            auto e = euler_from_quat(order, q);
            INFO(euler_order_name(order) << " sample " << i);
            CHECK(angle_between(quat_from_euler(order, e), q) < 1e-9);
            CHECK(std::fabs(e[1]) <= kPi / 2 + 1e-12);
        }
        // Gimbal lock: the middle angle at +-90 degrees.
        for (double b : {kPi / 2, -kPi / 2}) {
            Quat q = quat_from_euler(order, {0.4, b, -0.9});
            auto e = euler_from_quat(order, q);
            INFO(euler_order_name(order) << " gimbal " << b);
            CHECK(angle_between(quat_from_euler(order, e), q) < 1e-7);
        }
    }
}

TEST_CASE("rotation: euler_near picks the solution closest to the previous frame",
          "[motion][rotation]") {
    // 179 -> -179 degrees about Z must come out as 181, not jump by 358 degrees.
    Quat q = quat_from_euler(EulerOrder::kZXY, {radians(-179), radians(10), radians(5)});
    auto e = euler_near(EulerOrder::kZXY, q, {radians(179), radians(10), radians(5)});
    CHECK(degrees(e[0]) == Approx(181).margin(1e-9));
    CHECK(degrees(e[1]) == Approx(10).margin(1e-9));
    CHECK(angle_between(quat_from_euler(EulerOrder::kZXY, e), q) < 1e-12);
    // The second solution (a + 180, 180 - b, c + 180) when the previous frame was there.
    Quat r = quat_from_euler(EulerOrder::kXYZ, {radians(20), radians(100), radians(30)});
    auto f = euler_near(EulerOrder::kXYZ, r, {radians(20), radians(99), radians(30)});
    CHECK(degrees(f[1]) == Approx(100).margin(1e-9));
    CHECK(angle_between(quat_from_euler(EulerOrder::kXYZ, f), r) < 1e-12);
}

TEST_CASE("rotation: matrix, quaternion and 6D round trips", "[motion][rotation]") {
    std::mt19937 rng(11);
    for (int i = 0; i < 1000; ++i) {
        Quat q = random_quat(rng);
        CHECK(angle_between(quat_from_matrix(matrix_from_quat(q)), q) < 1e-9);
        Rot6 six = rot6_from_quat(q);
        Mat3 m = matrix_from_quat(q);
        // 6D is the first two rows of the matrix.
        CHECK(six[0] == Approx(m(0, 0)));
        CHECK(six[4] == Approx(m(1, 1)));
        CHECK(max_abs_diff(matrix_from_rot6(six), m) < 1e-12);
        CHECK(angle_between(quat_from_rot6(six), q) < 1e-9);
    }
    // A perturbed 6D (what a network predicts) still decodes to a proper rotation.
    Mat3 r = matrix_from_rot6({1.1, 0.2, -0.1, 0.3, 0.8, 0.05});
    Mat3 rrt = r * transpose(r);
    CHECK(max_abs_diff(rrt, Mat3::identity()) < 1e-12);
}

TEST_CASE("rotation: vectors rotate as the matrix says", "[motion][rotation]") {
    Quat q = quat_from_axis_angle({0, 0, 1}, kPi / 2);
    Vec3 v = rotate(q, {1, 0, 0});
    CHECK(v.x == Approx(0).margin(1e-12));
    CHECK(v.y == Approx(1));
    std::mt19937 rng(3);
    for (int i = 0; i < 100; ++i) {
        Quat r = random_quat(rng);
        Vec3 a{0.3, -1.2, 2.0};
        Vec3 b = rotate(r, a);
        Vec3 c = matrix_from_quat(r) * a;
        CHECK(norm(b - c) < 1e-12);
    }
}

TEST_CASE("rotation: slerp follows the shorter arc at constant speed", "[motion][rotation]") {
    Quat a = quat_from_axis_angle({0, 1, 0}, 0.2);
    Quat b = quat_from_axis_angle({0, 1, 0}, 1.0);
    Quat mid = slerp(a, b, 0.25);
    CHECK(angle_between(mid, quat_from_axis_angle({0, 1, 0}, 0.4)) < 1e-12);
    // -b is the same rotation: the result must not go the long way round.
    Quat neg{-b.w, -b.x, -b.y, -b.z};
    CHECK(angle_between(slerp(a, neg, 0.5), quat_from_axis_angle({0, 1, 0}, 0.6)) < 1e-12);
}

TEST_CASE("rotation: heading split separates the rotation about +Y from the tilt",
          "[motion][rotation]") {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-3.1, 3.1);
    std::uniform_real_distribution<double> small(-1.2, 1.2);
    for (int i = 0; i < 300; ++i) {
        double heading = u(rng);
        double azimuth = u(rng);
        Quat tilt = quat_from_axis_angle({std::cos(azimuth), 0, std::sin(azimuth)}, small(rng));
        Quat q = quat_from_heading(heading) * tilt;
        HeadingSplit s = split_heading(q);
        CHECK(std::fabs(wrap_angle(s.heading - heading)) < 1e-12);
        CHECK(angle_between(s.tilt, tilt) < 1e-12);
        // Tilt first, heading second gives the same heading (the tilt axis turns, stays flat).
        CHECK(std::fabs(wrap_angle(split_heading(tilt * quat_from_heading(heading)).heading -
                                   heading)) < 1e-12);
    }
    HeadingSplit pure = split_heading(quat_from_heading(2.5));
    CHECK(pure.heading == Approx(2.5));
    CHECK(angle_between(pure.tilt, Quat::identity()) < 1e-12);
    CHECK(wrap_angle(3 * kPi) == Approx(kPi));
    CHECK(wrap_angle(-kPi) == Approx(kPi));
}

TEST_CASE("rotation: euler_near stays continuous through gimbal lock", "[motion][rotation]") {
    // The middle angle sweeps through +90 degrees: every frame decodes to its rotation and no
    // angle jumps by more than the motion itself.
    for (EulerOrder order : kOrders) {
        std::array<double, 3> previous{};
        for (int t = 0; t <= 40; ++t) {
            std::array<double, 3> truth = {radians(10 + t), radians(70 + t), radians(20 - t)};
            Quat q = quat_from_euler(order, truth);
            auto e = t == 0 ? euler_from_quat(order, q) : euler_near(order, q, previous);
            INFO(euler_order_name(order) << " frame " << t);
            CHECK(angle_between(quat_from_euler(order, e), q) < 1e-6);
            if (t > 0) {
                // Near the lock the split between first and last angle is free; their sum
                // (or difference) still moves by about a degree per frame.
                CHECK(std::fabs(e[1] - previous[1]) < radians(5));
            }
            previous = e;
        }
    }
}
