#pragma once

#include <array>
#include <cmath>
#include <string>
#include <string_view>

#include "common/util/status.h"

// Small fixed-size 3D math in double precision: vectors, unit quaternions, 3x3 rotation
// matrices, Euler angles in any of the six Tait-Bryan orders and the 6D representation.
//
// Conventions (all of sb::motion):
// - Right-handed coordinates, Y up, metres, radians (BVH files hold degrees; bvh.cpp converts).
// - Rotations act on column vectors: v_world = R * v_local. Composition `a * b` applies b first.
// - Euler order as BVH means it: CHANNELS "Zrotation Xrotation Yrotation" is order kZXY and
//   R = Rz(angles[0]) * Rx(angles[1]) * Ry(angles[2]) (intrinsic rotations in listed order).
// - 6D = the first two rows of the rotation matrix: {R00, R01, R02, R10, R11, R12}.
namespace sb::motion {

struct Vec3 {
    double x = 0, y = 0, z = 0;

    Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
    Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
    Vec3 operator-() const { return {-x, -y, -z}; }
    Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
    Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
    Vec3& operator+=(const Vec3& o) {
        x += o.x;
        y += o.y;
        z += o.z;
        return *this;
    }
    Vec3& operator-=(const Vec3& o) {
        x -= o.x;
        y -= o.y;
        z -= o.z;
        return *this;
    }
    double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
    bool operator==(const Vec3&) const = default;
};

double dot(const Vec3& a, const Vec3& b);
Vec3 cross(const Vec3& a, const Vec3& b);
double norm(const Vec3& v);
// v / |v|; the zero vector stays zero.
Vec3 normalized(const Vec3& v);
// Linear interpolation a + (b - a) * t.
Vec3 lerp(const Vec3& a, const Vec3& b, double t);

// A rotation as a unit quaternion (w, x, y, z). q and -q are the same rotation.
struct Quat {
    double w = 1, x = 0, y = 0, z = 0;

    static Quat identity() { return {}; }
    bool operator==(const Quat&) const = default;
};

Quat operator*(const Quat& a, const Quat& b);  // Hamilton product: apply b, then a
Quat conjugate(const Quat& q);                 // the inverse of a unit quaternion
Quat normalized(const Quat& q);                // identity for a zero quaternion
double dot(const Quat& a, const Quat& b);
Vec3 rotate(const Quat& q, const Vec3& v);
// Rotation by `radians` about `axis` (any non-zero length).
Quat quat_from_axis_angle(const Vec3& axis, double radians);
// Angle of the rotation that takes a to b, in [0, pi] radians (sign of q ignored).
double angle_between(const Quat& a, const Quat& b);
// Spherical interpolation along the shorter arc; t in [0, 1].
Quat slerp(const Quat& a, const Quat& b, double t);
// Returns q or -q, whichever is closer to `reference` (keeps sequences sign-continuous).
Quat same_hemisphere(const Quat& q, const Quat& reference);

// Row-major 3x3 matrix: m[row * 3 + col].
struct Mat3 {
    std::array<double, 9> m{1, 0, 0, 0, 1, 0, 0, 0, 1};

    double operator()(int row, int col) const { return m[static_cast<size_t>(row * 3 + col)]; }
    double& operator()(int row, int col) { return m[static_cast<size_t>(row * 3 + col)]; }
    static Mat3 identity() { return {}; }
};

Mat3 operator*(const Mat3& a, const Mat3& b);
Vec3 operator*(const Mat3& a, const Vec3& v);
Mat3 transpose(const Mat3& a);
Mat3 matrix_from_quat(const Quat& q);
// Nearest rotation for a proper rotation matrix (Shepperd's method, then normalized).
Quat quat_from_matrix(const Mat3& r);

enum class Axis { kX = 0, kY = 1, kZ = 2 };
Vec3 axis_vector(Axis axis);
char axis_letter(Axis axis);  // 'X', 'Y', 'Z'

// One of the six Tait-Bryan orders, named by the axis sequence as written in a BVH CHANNELS line.
enum class EulerOrder { kXYZ, kXZY, kYXZ, kYZX, kZXY, kZYX };
std::array<Axis, 3> euler_axes(EulerOrder order);
std::string_view euler_order_name(EulerOrder order);  // "ZXY"
// The order whose axes are `axes`; InvalidArgument if an axis repeats.
Result<EulerOrder> euler_order_from_axes(const std::array<Axis, 3>& axes);

// R = R_{axes[0]}(angles[0]) * R_{axes[1]}(angles[1]) * R_{axes[2]}(angles[2]), radians.
Quat quat_from_euler(EulerOrder order, const std::array<double, 3>& angles);
Mat3 matrix_from_euler(EulerOrder order, const std::array<double, 3>& angles);
// Angles such that quat_from_euler(order, angles) is the rotation. The middle angle lies in
// [-pi/2, pi/2], the others in [-pi, pi]. At gimbal lock (middle angle +-pi/2) the last angle is
// set to 0. See euler_near for a choice that stays continuous over time.
std::array<double, 3> euler_from_quat(EulerOrder order, const Quat& q);
std::array<double, 3> euler_from_matrix(EulerOrder order, const Mat3& r);
// Of the two Euler solutions of `q` and their 2*pi shifts, the angles closest to `previous`:
// what a writer needs so that curves do not jump by 360 degrees between frames.
std::array<double, 3> euler_near(EulerOrder order, const Quat& q,
                                 const std::array<double, 3>& previous);

// 6D representation: the first two rows of the rotation matrix.
using Rot6 = std::array<double, 6>;
Rot6 rot6_from_matrix(const Mat3& r);
Rot6 rot6_from_quat(const Quat& q);
// Gram-Schmidt on the two rows (any non-degenerate input gives a rotation), third row = cross.
Mat3 matrix_from_rot6(const Rot6& six);
Quat quat_from_rot6(const Rot6& six);

// Splits q = heading * tilt, where heading is a rotation about the up axis (+Y) and tilt is a
// rotation about a horizontal axis (it has no component about Y). Used to remove the facing
// direction from the root orientation. Degenerate only for a 180-degree tilt (upside down),
// where heading is taken as the identity.
struct HeadingSplit {
    double heading = 0;  // radians about +Y, in (-pi, pi]
    Quat tilt;           // q with the heading removed
};
HeadingSplit split_heading(const Quat& q);
Quat quat_from_heading(double heading);  // rotation by `heading` radians about +Y

// Wraps an angle to (-pi, pi].
double wrap_angle(double radians);

constexpr double kPi = 3.14159265358979323846;
constexpr double degrees(double radians) { return radians * (180.0 / kPi); }
constexpr double radians(double degrees) { return degrees * (kPi / 180.0); }

}  // namespace sb::motion
