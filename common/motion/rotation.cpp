#include "common/motion/rotation.h"

#include <algorithm>
#include <cmath>

namespace sb::motion {

double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

double norm(const Vec3& v) { return std::sqrt(dot(v, v)); }

Vec3 normalized(const Vec3& v) {
    double n = norm(v);
    return n > 0 ? v / n : Vec3{};
}

Vec3 lerp(const Vec3& a, const Vec3& b, double t) { return a + (b - a) * t; }

Quat operator*(const Quat& a, const Quat& b) {
    return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

Quat conjugate(const Quat& q) { return {q.w, -q.x, -q.y, -q.z}; }

double dot(const Quat& a, const Quat& b) { return a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z; }

Quat normalized(const Quat& q) {
    double n = std::sqrt(dot(q, q));
    if (!(n > 0) || !std::isfinite(n)) return Quat::identity();
    return {q.w / n, q.x / n, q.y / n, q.z / n};
}

Vec3 rotate(const Quat& q, const Vec3& v) {
    // v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z): cheaper than building q v q*.
    Vec3 u{q.x, q.y, q.z};
    Vec3 t = cross(u, v) * 2.0;
    return v + t * q.w + cross(u, t);
}

Quat quat_from_axis_angle(const Vec3& axis, double radians) {
    Vec3 a = normalized(axis);
    double s = std::sin(radians / 2);
    return {std::cos(radians / 2), a.x * s, a.y * s, a.z * s};
}

double angle_between(const Quat& a, const Quat& b) {
    // atan2 of the relative rotation's vector and scalar parts: acos(dot) loses half the digits
    // near 0 (it cannot resolve angles below ~3e-8 rad).
    Quat r = conjugate(normalized(a)) * normalized(b);
    double v = std::sqrt(r.x * r.x + r.y * r.y + r.z * r.z);
    return 2 * std::atan2(v, std::fabs(r.w));
}

Quat same_hemisphere(const Quat& q, const Quat& reference) {
    return dot(q, reference) < 0 ? Quat{-q.w, -q.x, -q.y, -q.z} : q;
}

Quat slerp(const Quat& a, const Quat& b_in, double t) {
    Quat b = same_hemisphere(b_in, a);
    // The angle between a and b as 4D unit vectors, from |a - b| and |a + b|: accurate for
    // small angles, where acos(dot) would lose half the digits.
    Quat diff{a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z};
    Quat sum{a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z};
    double theta = 2 * std::atan2(std::sqrt(dot(diff, diff)), std::sqrt(dot(sum, sum)));
    if (theta < 1e-6) {
        // Normalized lerp differs from slerp by O(theta^3): below rounding here.
        return normalized(Quat{a.w + (b.w - a.w) * t, a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t,
                               a.z + (b.z - a.z) * t});
    }
    double sa = std::sin((1 - t) * theta) / std::sin(theta);
    double sb = std::sin(t * theta) / std::sin(theta);
    return normalized(
        Quat{sa * a.w + sb * b.w, sa * a.x + sb * b.x, sa * a.y + sb * b.y, sa * a.z + sb * b.z});
}

Mat3 operator*(const Mat3& a, const Mat3& b) {
    Mat3 r;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            r(i, j) = a(i, 0) * b(0, j) + a(i, 1) * b(1, j) + a(i, 2) * b(2, j);
        }
    }
    return r;
}

Vec3 operator*(const Mat3& a, const Vec3& v) {
    return {a(0, 0) * v.x + a(0, 1) * v.y + a(0, 2) * v.z,
            a(1, 0) * v.x + a(1, 1) * v.y + a(1, 2) * v.z,
            a(2, 0) * v.x + a(2, 1) * v.y + a(2, 2) * v.z};
}

Mat3 transpose(const Mat3& a) {
    Mat3 r;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) r(i, j) = a(j, i);
    }
    return r;
}

Mat3 matrix_from_quat(const Quat& q_in) {
    Quat q = normalized(q_in);
    double w = q.w, x = q.x, y = q.y, z = q.z;
    Mat3 r;
    r.m = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
           2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
           2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    return r;
}

Quat quat_from_matrix(const Mat3& r) {
    // Shepperd: pick the largest of w, x, y, z to divide by, for accuracy near 180 degrees.
    double trace = r(0, 0) + r(1, 1) + r(2, 2);
    Quat q;
    if (trace > r(0, 0) && trace > r(1, 1) && trace > r(2, 2)) {
        double s = std::sqrt(1 + trace) * 2;
        q = {s / 4, (r(2, 1) - r(1, 2)) / s, (r(0, 2) - r(2, 0)) / s, (r(1, 0) - r(0, 1)) / s};
    } else if (r(0, 0) > r(1, 1) && r(0, 0) > r(2, 2)) {
        double s = std::sqrt(std::max(0.0, 1 + r(0, 0) - r(1, 1) - r(2, 2))) * 2;
        q = {(r(2, 1) - r(1, 2)) / s, s / 4, (r(0, 1) + r(1, 0)) / s, (r(0, 2) + r(2, 0)) / s};
    } else if (r(1, 1) > r(2, 2)) {
        double s = std::sqrt(std::max(0.0, 1 + r(1, 1) - r(0, 0) - r(2, 2))) * 2;
        q = {(r(0, 2) - r(2, 0)) / s, (r(0, 1) + r(1, 0)) / s, s / 4, (r(1, 2) + r(2, 1)) / s};
    } else {
        double s = std::sqrt(std::max(0.0, 1 + r(2, 2) - r(0, 0) - r(1, 1))) * 2;
        q = {(r(1, 0) - r(0, 1)) / s, (r(0, 2) + r(2, 0)) / s, (r(1, 2) + r(2, 1)) / s, s / 4};
    }
    q = normalized(q);
    return q.w < 0 ? Quat{-q.w, -q.x, -q.y, -q.z} : q;
}

Vec3 axis_vector(Axis axis) {
    switch (axis) {
        case Axis::kX:
            return {1, 0, 0};
        case Axis::kY:
            return {0, 1, 0};
        case Axis::kZ:
            return {0, 0, 1};
    }
    return {};
}

char axis_letter(Axis axis) { return static_cast<char>('X' + static_cast<int>(axis)); }

std::array<Axis, 3> euler_axes(EulerOrder order) {
    switch (order) {
        case EulerOrder::kXYZ:
            return {Axis::kX, Axis::kY, Axis::kZ};
        case EulerOrder::kXZY:
            return {Axis::kX, Axis::kZ, Axis::kY};
        case EulerOrder::kYXZ:
            return {Axis::kY, Axis::kX, Axis::kZ};
        case EulerOrder::kYZX:
            return {Axis::kY, Axis::kZ, Axis::kX};
        case EulerOrder::kZXY:
            return {Axis::kZ, Axis::kX, Axis::kY};
        case EulerOrder::kZYX:
            return {Axis::kZ, Axis::kY, Axis::kX};
    }
    return {Axis::kX, Axis::kY, Axis::kZ};
}

std::string_view euler_order_name(EulerOrder order) {
    switch (order) {
        case EulerOrder::kXYZ:
            return "XYZ";
        case EulerOrder::kXZY:
            return "XZY";
        case EulerOrder::kYXZ:
            return "YXZ";
        case EulerOrder::kYZX:
            return "YZX";
        case EulerOrder::kZXY:
            return "ZXY";
        case EulerOrder::kZYX:
            return "ZYX";
    }
    return "?";
}

Result<EulerOrder> euler_order_from_axes(const std::array<Axis, 3>& axes) {
    for (EulerOrder order : {EulerOrder::kXYZ, EulerOrder::kXZY, EulerOrder::kYXZ, EulerOrder::kYZX,
                             EulerOrder::kZXY, EulerOrder::kZYX}) {
        if (euler_axes(order) == axes) return order;
    }
    return Status::invalid_argument(std::string("rotation axes ") + axis_letter(axes[0]) +
                                    axis_letter(axes[1]) + axis_letter(axes[2]) +
                                    " repeat an axis (expected a permutation of XYZ)");
}

Quat quat_from_euler(EulerOrder order, const std::array<double, 3>& angles) {
    auto axes = euler_axes(order);
    Quat q;
    for (int i = 0; i < 3; ++i) {
        q = q * quat_from_axis_angle(axis_vector(axes[static_cast<size_t>(i)]),
                                     angles[static_cast<size_t>(i)]);
    }
    return normalized(q);
}

Mat3 matrix_from_euler(EulerOrder order, const std::array<double, 3>& angles) {
    return matrix_from_quat(quat_from_euler(order, angles));
}

namespace {

// +1 when (i, j, k) is a cyclic (even) permutation of (0, 1, 2), -1 otherwise.
double parity(int i, int j) { return ((j - i + 3) % 3 == 1) ? 1.0 : -1.0; }

}  // namespace

std::array<double, 3> euler_from_matrix(EulerOrder order, const Mat3& r) {
    // For R = Ri(a) Rj(b) Rk(c): R[i][k] = s sin b, R[j][k] = -s sin a cos b,
    // R[k][k] = cos a cos b, R[i][j] = -s cos b sin c, R[i][i] = cos b cos c.
    auto axes = euler_axes(order);
    int i = static_cast<int>(axes[0]), j = static_cast<int>(axes[1]), k = static_cast<int>(axes[2]);
    double s = parity(i, j);
    double sin_b = std::clamp(s * r(i, k), -1.0, 1.0);
    double cos_b = std::hypot(r(i, i), r(i, j));
    double b = std::atan2(sin_b, cos_b);
    double a = 0, c = 0;
    if (cos_b > 1e-9) {
        a = std::atan2(-s * r(j, k), r(k, k));
        c = std::atan2(-s * r(i, j), r(i, i));
    } else {
        // Gimbal lock: only a +- c is defined; put it all in a (c = 0), R = Ri(a) Rj(b).
        a = std::atan2(s * r(k, j), r(j, j));
    }
    return {a, b, c};
}

std::array<double, 3> euler_from_quat(EulerOrder order, const Quat& q) {
    return euler_from_matrix(order, matrix_from_quat(q));
}

double wrap_angle(double radians) {
    double r = std::remainder(radians, 2 * kPi);  // in [-pi, pi]
    return r <= -kPi ? r + 2 * kPi : r;
}

std::array<double, 3> euler_near(EulerOrder order, const Quat& q,
                                 const std::array<double, 3>& previous) {
    auto near = [](double angle, double reference) {
        return reference + wrap_angle(angle - reference);
    };
    auto shifted = [&](const std::array<double, 3>& e) {
        return std::array<double, 3>{near(e[0], previous[0]), near(e[1], previous[1]),
                                     near(e[2], previous[2])};
    };
    auto distance = [&](const std::array<double, 3>& e) {
        return std::fabs(e[0] - previous[0]) + std::fabs(e[1] - previous[1]) +
               std::fabs(e[2] - previous[2]);
    };
    std::array<double, 3> first = euler_from_quat(order, q);
    auto axes = euler_axes(order);
    if (std::fabs(std::cos(first[1])) < 1e-6) {
        // Gimbal lock: keep the last angle where it was and solve the first one for it.
        double c = previous[2];
        Quat rest = q * quat_from_axis_angle(axis_vector(axes[2]), -c) *
                    quat_from_axis_angle(axis_vector(axes[1]), -first[1]);
        Vec3 axis = axis_vector(axes[0]);
        double a = 2 * std::atan2(rest.x * axis.x + rest.y * axis.y + rest.z * axis.z, rest.w);
        return shifted({a, first[1], c});
    }
    // The other solution of the same rotation: (a + pi, pi - b, c + pi).
    std::array<double, 3> second = {first[0] + kPi, kPi - first[1], first[2] + kPi};
    auto one = shifted(first);
    auto two = shifted(second);
    return distance(two) < distance(one) ? two : one;
}

Rot6 rot6_from_matrix(const Mat3& r) {
    return {r(0, 0), r(0, 1), r(0, 2), r(1, 0), r(1, 1), r(1, 2)};
}

Rot6 rot6_from_quat(const Quat& q) { return rot6_from_matrix(matrix_from_quat(q)); }

Mat3 matrix_from_rot6(const Rot6& six) {
    Vec3 a{six[0], six[1], six[2]};
    Vec3 b{six[3], six[4], six[5]};
    Vec3 r0 = normalized(a);
    if (norm(r0) == 0) r0 = {1, 0, 0};
    Vec3 r1 = normalized(b - r0 * dot(r0, b));
    if (norm(r1) == 0) {
        // b parallel to a: any unit vector orthogonal to r0 keeps the result a rotation.
        Vec3 helper = std::fabs(r0.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
        r1 = normalized(cross(cross(r0, helper), r0));
    }
    Vec3 r2 = cross(r0, r1);
    Mat3 r;
    r.m = {r0.x, r0.y, r0.z, r1.x, r1.y, r1.z, r2.x, r2.y, r2.z};
    return r;
}

Quat quat_from_rot6(const Rot6& six) { return quat_from_matrix(matrix_from_rot6(six)); }

HeadingSplit split_heading(const Quat& q_in) {
    Quat q = normalized(q_in);
    // The twist about Y is the projection (w, 0, y, 0); q = twist * tilt with tilt about a
    // horizontal axis (the same twist results for q = tilt' * twist).
    double n = std::hypot(q.w, q.y);
    HeadingSplit split;
    if (n < 1e-9) {
        split.heading = 0;
        split.tilt = q;
        return split;
    }
    Quat twist{q.w / n, 0, q.y / n, 0};
    split.heading = wrap_angle(2 * std::atan2(twist.y, twist.w));
    split.tilt = normalized(conjugate(twist) * q);
    return split;
}

Quat quat_from_heading(double heading) { return quat_from_axis_angle({0, 1, 0}, heading); }

}  // namespace sb::motion
