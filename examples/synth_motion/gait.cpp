#include "examples/synth_motion/gait.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <vector>

#include "common/motion/rotation.h"
#include "examples/synth_motion/random.h"

namespace sb::synth {
namespace {

using motion::cross;
using motion::kPi;
using motion::Quat;
using motion::radians;
using motion::Vec3;

// ---- the rig ------------------------------------------------------------------------------

enum JointIndex : int {
    kHips,
    kSpine,
    kSpine1,
    kSpine2,
    kNeck,
    kHead,
    kLeftShoulder,
    kLeftArm,
    kLeftForeArm,
    kLeftHand,
    kRightShoulder,
    kRightArm,
    kRightForeArm,
    kRightHand,
    kLeftUpLeg,
    kLeftLeg,
    kLeftFoot,
    kLeftToeBase,
    kRightUpLeg,
    kRightLeg,
    kRightFoot,
    kRightToeBase,
    kJointCount,
};

// Rest-pose geometry, metres. The feet are flat on the floor in the rest pose.
constexpr double kThigh = 0.43;
constexpr double kShin = 0.41;
constexpr double kHipDrop = 0.06;  // hip joints below the pelvis joint
constexpr double kHipHalfWidth = 0.09;
constexpr double kAnkleHeight = 0.07;
const Vec3 kBallFromAnkle{0, -0.05, 0.13};  // the ToeBase joint, in the foot's frame
const Vec3 kHeelFromAnkle{0, -kAnkleHeight, -0.05};
constexpr double kStandingPelvisHeight = kHipDrop + kThigh + kShin + kAnkleHeight;  // 0.97 m
// The legs never straighten completely: the knee keeps ~7 degrees (and IK stays well defined).
constexpr double kReachFraction = 0.998;

constexpr int kSideLeft = 0;
constexpr int kSideRight = 1;

// Internal time grid for the path, the gait phase and the pelvis height.
constexpr double kGridRate = 240.0;
constexpr double kLeadIn = 3.0;   // seconds simulated before t = 0, so feet have a history
constexpr double kLeadOut = 2.0;  // and after the end, so the last swing has a target

Quat rot_x(double a) { return motion::quat_from_axis_angle({1, 0, 0}, a); }
Quat rot_y(double a) { return motion::quat_from_axis_angle({0, 1, 0}, a); }
Quat rot_z(double a) { return motion::quat_from_axis_angle({0, 0, 1}, a); }

double smoothstep(double x) {
    x = std::clamp(x, 0.0, 1.0);
    return x * x * (3 - 2 * x);
}

// Cubic Hermite basis on s in [0, 1]: values p0, p1 and derivatives (per unit s) m0, m1.
Vec3 hermite(const Vec3& p0, const Vec3& m0, const Vec3& p1, const Vec3& m1, double s) {
    double s2 = s * s;
    double s3 = s2 * s;
    return p0 * (2 * s3 - 3 * s2 + 1) + m0 * (s3 - 2 * s2 + s) + p1 * (-2 * s3 + 3 * s2) +
           m1 * (s3 - s2);
}

double lerp_angle(double a, double b, double t) { return a + motion::wrap_angle(b - a) * t; }

Vec3 heading_forward(double heading) { return {std::sin(heading), 0, std::cos(heading)}; }
Vec3 heading_left(double heading) { return {std::cos(heading), 0, -std::sin(heading)}; }

// ---- the path: speed, yaw rate and gait phase on a fixed time grid -------------------------

struct PathGrid {
    double t0 = 0;  // time of sample 0, seconds (negative: the lead-in)
    std::vector<double> x, z, heading, speed, yaw_rate, phase;

    size_t size() const { return x.size(); }

    // Linear interpolation of a grid quantity at time t (clamped to the grid).
    double at(const std::vector<double>& values, double t) const {
        double f = (t - t0) * kGridRate;
        f = std::clamp(f, 0.0, static_cast<double>(values.size() - 1));
        size_t i = std::min(static_cast<size_t>(f), values.size() - 2);
        double w = f - static_cast<double>(i);
        return values[i] * (1 - w) + values[i + 1] * w;
    }
    // The time at which the (strictly increasing) phase reaches `target`.
    double time_at_phase(double target) const {
        auto it = std::lower_bound(phase.begin(), phase.end(), target);
        if (it == phase.begin()) return t0;
        if (it == phase.end()) return t0 + static_cast<double>(phase.size() - 1) / kGridRate;
        size_t i = static_cast<size_t>(it - phase.begin());
        double w = (target - phase[i - 1]) / (phase[i] - phase[i - 1]);
        return t0 + (static_cast<double>(i - 1) + w) / kGridRate;
    }
};

// A piece of the route: hold a speed factor and a yaw rate for a while.
struct Segment {
    double duration;     // s
    double speed_scale;  // times the style's speed
    double yaw_rate;     // rad/s, + turns left
};

std::vector<Segment> plan_segments(Rng& rng, double total) {
    std::vector<Segment> segments;
    double covered = 0;
    // Start on a straight so every clip opens with a clean walk.
    segments.push_back({rng.uniform(1.5, 3.0) + kLeadIn, rng.uniform(0.9, 1.1), 0.0});
    covered += segments.back().duration;
    while (covered < total) {
        double kind = rng.uniform();
        Segment s{};
        if (kind < 0.28) {  // straight
            s = {rng.uniform(1.5, 4.0), rng.uniform(0.85, 1.15), 0.0};
        } else if (kind < 0.58) {  // gentle curve
            s = {rng.uniform(2.0, 4.0), rng.uniform(0.8, 1.1),
                 rng.sign() * radians(rng.uniform(8, 25))};
        } else if (kind < 0.8) {  // sharp curve or turn, slower
            s = {rng.uniform(1.0, 2.5), rng.uniform(0.6, 0.85),
                 rng.sign() * radians(rng.uniform(45, 90))};
        } else {  // speed change, possibly while drifting
            s = {rng.uniform(1.5, 3.5),
                 rng.sign() > 0 ? rng.uniform(1.15, 1.4) : rng.uniform(0.5, 0.75),
                 radians(rng.uniform(-6, 6))};
        }
        segments.push_back(s);
        covered += s.duration;
    }
    return segments;
}

PathGrid build_path(Rng& rng, const GaitParams& params, double duration) {
    const double total = kLeadIn + duration + kLeadOut;
    std::vector<Segment> segments = plan_segments(rng, total);
    const double start_heading = rng.uniform(-kPi, kPi);
    const double start_phase = rng.uniform();

    PathGrid grid;
    grid.t0 = -kLeadIn;
    const size_t n = static_cast<size_t>(std::ceil(total * kGridRate)) + 2;
    for (auto* v : {&grid.x, &grid.z, &grid.heading, &grid.speed, &grid.yaw_rate, &grid.phase}) {
        v->resize(n);
    }
    // Two cascaded first-order lags per signal: targets change in steps, the walk smoothly.
    constexpr double kSpeedLag = 0.45;  // s
    constexpr double kYawLag = 0.3;     // s
    const double dt = 1.0 / kGridRate;
    double speed_a = segments[0].speed_scale, speed_b = speed_a;
    double yaw_a = segments[0].yaw_rate, yaw_b = yaw_a;
    double x = 0, z = 0, heading = 0, phase = start_phase;
    size_t segment = 0;
    double segment_end = segments[0].duration;
    for (size_t i = 0; i < n; ++i) {
        double elapsed = static_cast<double>(i) * dt;
        while (elapsed >= segment_end && segment + 1 < segments.size()) {
            ++segment;
            segment_end += segments[segment].duration;
        }
        speed_a += (segments[segment].speed_scale - speed_a) * dt / kSpeedLag;
        speed_b += (speed_a - speed_b) * dt / kSpeedLag;
        yaw_a += (segments[segment].yaw_rate - yaw_a) * dt / kYawLag;
        yaw_b += (yaw_a - yaw_b) * dt / kYawLag;
        double speed = params.speed * speed_b;
        // Cadence grows with speed more slowly than speed: step length grows too.
        double cadence = params.cadence * std::pow(speed_b, 0.45);  // steps per minute
        grid.x[i] = x;
        grid.z[i] = z;
        grid.heading[i] = heading;
        grid.speed[i] = speed;
        grid.yaw_rate[i] = yaw_b;
        grid.phase[i] = phase;
        x += speed * std::sin(heading) * dt;
        z += speed * std::cos(heading) * dt;
        heading += yaw_b * dt;
        phase += cadence / 120.0 * dt;  // strides per second = steps per minute / 120
    }
    // Put the walker at the origin at t = 0, facing `start_heading`.
    double x0 = grid.at(grid.x, 0.0), z0 = grid.at(grid.z, 0.0);
    double turn = start_heading - grid.at(grid.heading, 0.0);
    double c = std::cos(turn), s = std::sin(turn);
    for (size_t i = 0; i < n; ++i) {
        double dx = grid.x[i] - x0, dz = grid.z[i] - z0;
        // Rotation about +Y by `turn`: x' = c x + s z, z' = -s x + c z.
        grid.x[i] = c * dx + s * dz;
        grid.z[i] = -s * dx + c * dz;
        grid.heading[i] += turn;
    }
    return grid;
}

// ---- footsteps ----------------------------------------------------------------------------

struct Footfall {
    Vec3 ankle;  // ankle position while the foot is flat, metres
    double yaw;  // foot direction, radians about +Y
};

struct FootPose {
    Vec3 ankle;
    double yaw = 0;
    double pitch = 0;     // + toes down
    double toe_bend = 0;  // ToeBase rotation about its X axis
    double swing = -1;    // progress through the swing in [0, 1); -1 in stance
};

class GaitPlan {
public:
    GaitPlan(const GaitParams& params, PathGrid grid) : params_(params), grid_(std::move(grid)) {
        plan_footfalls();
        plan_pelvis_height();
    }

    const PathGrid& grid() const { return grid_; }
    const GaitParams& params() const { return params_; }

    double phase(double t) const { return grid_.at(grid_.phase, t); }
    double heading(double t) const { return grid_.at(grid_.heading, t); }

    FootPose foot(int side, double t) const {
        double phi = phase(t) + (side == kSideRight ? 0.5 : 0.0);
        double k = std::floor(phi);
        return foot_at(side, static_cast<long>(k), phi - k);
    }

    // Pelvis orientation and horizontal position at t; height from the planned profile.
    struct Pelvis {
        Vec3 position;
        Quat rotation;
        double yaw_swing = 0;   // the stride oscillation part of the yaw
        double roll_swing = 0;  // the stride oscillation part of the roll
        double pitch = 0;       // total pitch
    };
    Pelvis pelvis(double t) const {
        Pelvis p = pelvis_planar(t);
        p.position.y = grid_.at(pelvis_height_, t);
        return p;
    }

private:
    double stance() const { return params_.stance_fraction; }

    // Heel strike of foot `side` for stride k happens when its phase is k.
    const Footfall& footfall(int side, long k) const {
        long i = std::clamp(k - first_stride_[static_cast<size_t>(side)], 0L,
                            static_cast<long>(footfalls_[static_cast<size_t>(side)].size()) - 1);
        return footfalls_[static_cast<size_t>(side)][static_cast<size_t>(i)];
    }

    void plan_footfalls() {
        for (int side : {kSideLeft, kSideRight}) {
            double offset = side == kSideRight ? 0.5 : 0.0;
            long first = static_cast<long>(std::floor(grid_.phase.front() + offset)) - 1;
            long last = static_cast<long>(std::floor(grid_.phase.back() + offset)) + 1;
            first_stride_[static_cast<size_t>(side)] = first;
            auto& falls = footfalls_[static_cast<size_t>(side)];
            for (long k = first; k <= last; ++k) {
                // Place the foot where the path is a quarter stride (half a step) after its
                // heel strike: at heel strike the pelvis is midway between the feet. Half a
                // step width to its side, toes turned out.
                double t_mid = grid_.time_at_phase(static_cast<double>(k) + 0.25 - offset);
                double h = heading(t_mid);
                double lateral = (side == kSideLeft ? 1.0 : -1.0) * params_.step_width / 2;
                Vec3 centre{grid_.at(grid_.x, t_mid), kAnkleHeight, grid_.at(grid_.z, t_mid)};
                double yaw = h + (side == kSideLeft ? 1.0 : -1.0) * params_.toe_out;
                falls.push_back({centre + heading_left(h) * lateral, yaw});
            }
        }
    }

    // The foot of stride k at fraction u of its cycle: stance for u < stance(), swing after.
    FootPose foot_at(int side, long k, double u) const {
        if (u < stance()) return stance_pose(footfall(side, k), u);
        return swing_pose(side, k, (u - stance()) / (1 - stance()));
    }

    FootPose stance_pose(const Footfall& fall, double u) const {
        const double flat_from = 0.07;  // heel rocker until here
        const double heel_off = std::max(stance() - 0.22, flat_from + 0.1);  // then the heel lifts
        FootPose pose;
        pose.yaw = fall.yaw;
        Quat yaw = rot_y(fall.yaw);
        if (u < flat_from) {
            // Heel strike: the foot rolls down about the heel.
            pose.pitch = -params_.heel_strike * (1 - smoothstep(u / flat_from));
            Vec3 heel = fall.ankle + motion::rotate(yaw, kHeelFromAnkle);
            pose.ankle = heel - motion::rotate(yaw * rot_x(pose.pitch), kHeelFromAnkle);
        } else if (u < heel_off) {
            pose.ankle = fall.ankle;
        } else {
            // Push-off: the heel rises about the ball, the toes stay flat on the floor.
            double w = (u - heel_off) / (stance() - heel_off);
            pose.pitch = params_.toe_off * w * w;
            pose.toe_bend = -pose.pitch;
            Vec3 ball = fall.ankle + motion::rotate(yaw, kBallFromAnkle);
            pose.ankle = ball - motion::rotate(yaw * rot_x(pose.pitch), kBallFromAnkle);
        }
        return pose;
    }

    FootPose swing_pose(int side, long k, double s) const {
        const Footfall& from = footfall(side, k);
        const Footfall& to = footfall(side, k + 1);
        // Start and end where the stance poses leave off, with their velocities (per unit of
        // swing), so the foot leaves and lands without a jolt.
        const double du = 1e-4;
        const double swing_share = 1 - stance();
        FootPose lift = stance_pose(from, stance());
        FootPose before_lift = stance_pose(from, stance() - du);
        FootPose land = stance_pose(to, 0.0);
        FootPose after_land = stance_pose(to, du);
        Vec3 lift_velocity = (lift.ankle - before_lift.ankle) * (swing_share / du);
        Vec3 land_velocity = (after_land.ankle - land.ankle) * (swing_share / du);
        FootPose pose;
        pose.swing = s;
        pose.ankle = hermite(lift.ankle, lift_velocity, land.ankle, land_velocity, s);
        double bump = std::sin(kPi * s);
        pose.ankle.y += params_.foot_clearance * bump * bump;
        if (params_.circumduction > 0) {
            Vec3 travel = land.ankle - lift.ankle;
            travel.y = 0;
            Vec3 outward =
                motion::normalized(cross({0, 1, 0}, travel)) * (side == kSideLeft ? 1.0 : -1.0);
            pose.ankle += outward * (params_.circumduction * std::sin(kPi * s));
        }
        double w = smoothstep(s);
        pose.pitch = lift.pitch + (land.pitch - lift.pitch) * w;
        pose.toe_bend = lift.toe_bend * (1 - smoothstep(s / 0.35));
        pose.yaw = lerp_angle(from.yaw, to.yaw, w);
        return pose;
    }

    Pelvis pelvis_planar(double t) const {
        const GaitParams& g = params_;
        double phi = phase(t);  // left heel strike at integer phase
        double h = heading(t);
        double mid_left = 2 * kPi * (phi - stance() / 2);  // 0 at left mid-stance
        double speed = grid_.at(grid_.speed, t);
        double yaw_rate = grid_.at(grid_.yaw_rate, t);

        Pelvis p;
        p.yaw_swing = -g.pelvis_yaw * std::cos(2 * kPi * phi);  // left hip forward at left strike
        p.roll_swing = g.pelvis_roll * std::cos(mid_left);  // swing side drops in single support
        double turn_lean = -std::atan(speed * yaw_rate / 9.81) * 0.6;  // lean into curves
        double double_support = stance() - 0.5;
        p.pitch = g.pelvis_tilt + radians(1.5) * std::cos(4 * kPi * (phi - double_support / 2));
        p.rotation = rot_y(h + p.yaw_swing) * rot_x(p.pitch) * rot_z(p.roll_swing + turn_lean);
        Vec3 sway = heading_left(h) * (g.sway * std::cos(mid_left));
        p.position = Vec3{grid_.at(grid_.x, t), 0.0, grid_.at(grid_.z, t)} + sway;
        return p;
    }

    // The pelvis height: the style's carriage and bounce, lowered wherever a leg could not
    // reach its planned foot (a smoothed upper envelope, so the feet stay where planned).
    void plan_pelvis_height() {
        const GaitParams& g = params_;
        const size_t n = grid_.size();
        const double reach = kReachFraction * (kThigh + kShin);
        std::vector<double> wanted(n), deficit(n);
        for (size_t i = 0; i < n; ++i) {
            double t = grid_.t0 + static_cast<double>(i) / kGridRate;
            double phi = grid_.phase[i];
            double double_support = stance() - 0.5;
            wanted[i] = kStandingPelvisHeight - g.crouch -
                        g.bounce / 2 * std::cos(4 * kPi * (phi - double_support / 2));
            Pelvis p = pelvis_planar(t);
            double allowed = wanted[i];
            for (int side : {kSideLeft, kSideRight}) {
                Vec3 hip_offset{side == kSideLeft ? kHipHalfWidth : -kHipHalfWidth, -kHipDrop, 0};
                Vec3 hip = p.position + motion::rotate(p.rotation, hip_offset);
                FootPose planned = foot(side, t);
                // A foot early in its swing need not be reached: the knee folds and the foot
                // simply lifts. Only stance feet and feet about to land hold the pelvis down.
                if (planned.swing >= 0 && planned.swing < 0.7) continue;
                Vec3 ankle = planned.ankle;
                double dx = ankle.x - hip.x, dz = ankle.z - hip.z;
                double horizontal_sq = dx * dx + dz * dz;
                double rise = std::sqrt(std::max(0.0, reach * reach - horizontal_sq));
                allowed = std::min(allowed, ankle.y + rise - (hip.y - p.position.y));
            }
            deficit[i] = std::max(0.0, wanted[i] - allowed);
        }
        // Max filter then a triangle blur of the same half-width: the result is a smooth curve
        // that is never below the deficit (each blurred value averages maxima over windows that
        // all contain the point itself).
        const int half = static_cast<int>(0.05 * kGridRate);
        std::vector<double> envelope(n), smooth(n);
        for (size_t i = 0; i < n; ++i) {
            double m = 0;
            for (int d = -half; d <= half; ++d) {
                long j = std::clamp(static_cast<long>(i) + d, 0L, static_cast<long>(n) - 1);
                m = std::max(m, deficit[static_cast<size_t>(j)]);
            }
            envelope[i] = m;
        }
        for (size_t i = 0; i < n; ++i) {
            double sum = 0, weight = 0;
            for (int d = -half; d <= half; ++d) {
                long j = std::clamp(static_cast<long>(i) + d, 0L, static_cast<long>(n) - 1);
                double w = static_cast<double>(half + 1 - std::abs(d));
                sum += w * envelope[static_cast<size_t>(j)];
                weight += w;
            }
            smooth[i] = sum / weight;
        }
        pelvis_height_.resize(n);
        for (size_t i = 0; i < n; ++i) pelvis_height_[i] = wanted[i] - smooth[i];
    }

    GaitParams params_;
    PathGrid grid_;
    std::array<std::vector<Footfall>, 2> footfalls_;
    std::array<long, 2> first_stride_{};
    std::vector<double> pelvis_height_;
};

// ---- one frame ----------------------------------------------------------------------------

// World rotation of a segment whose bone points along -Y in the rest pose and whose hinge is its
// X axis: the bone toward `direction`, the front (+Z) as close to `front` as possible.
Quat bone_frame(const Vec3& direction, const Vec3& front) {
    Vec3 y = motion::normalized(direction) * -1.0;
    Vec3 z = front - y * motion::dot(front, y);
    if (motion::norm(z) < 1e-9) z = Vec3{0, 0, 1} - y * y.z;
    z = motion::normalized(z);
    Vec3 x = cross(y, z);
    motion::Mat3 r;
    for (int row = 0; row < 3; ++row) {
        r(row, 0) = x[row];
        r(row, 1) = y[row];
        r(row, 2) = z[row];
    }
    return motion::quat_from_matrix(r);
}

struct LegRotations {
    Quat up_leg, leg, foot, toe;  // local rotations
};

// Two-bone IK from the hip (world position, parent world rotation `pelvis`) to the planned foot.
LegRotations solve_leg(const Vec3& hip, const Quat& pelvis, const FootPose& foot,
                       const Vec3& knee_front) {
    Vec3 to_ankle = foot.ankle - hip;
    double d = motion::norm(to_ankle);
    const double d_max = (kThigh + kShin) * 0.9999;
    const double d_min = std::abs(kThigh - kShin) + 1e-3;
    double dc = std::clamp(d, d_min, d_max);
    Vec3 u = d > 1e-9 ? to_ankle / d : Vec3{0, -1, 0};
    Vec3 front = knee_front - u * motion::dot(knee_front, u);
    if (motion::norm(front) < 1e-9) front = {0, 0, 1};
    front = motion::normalized(front);
    // Law of cosines for the angle at the hip between the thigh and the hip-ankle line.
    double cos_hip = (kThigh * kThigh + dc * dc - kShin * kShin) / (2 * kThigh * dc);
    double sin_hip = std::sqrt(std::max(0.0, 1 - cos_hip * cos_hip));
    Vec3 knee = hip + (u * cos_hip + front * sin_hip) * kThigh;
    Vec3 ankle = hip + u * dc;

    Quat thigh_world = bone_frame(knee - hip, front);
    // The shin turns about the thigh's X axis only (a hinge): its front is the thigh's X
    // crossed with the shin's Y.
    Vec3 hinge = motion::rotate(thigh_world, {1, 0, 0});
    Vec3 shin_y = motion::normalized(knee - ankle);
    Quat shin_world = bone_frame(ankle - knee, cross(hinge, shin_y));
    Quat foot_world = rot_y(foot.yaw) * rot_x(foot.pitch);

    LegRotations r;
    r.up_leg = motion::conjugate(pelvis) * thigh_world;
    r.leg = motion::conjugate(thigh_world) * shin_world;
    r.foot = motion::conjugate(shin_world) * foot_world;
    r.toe = rot_x(foot.toe_bend);
    return r;
}

void pose_frame(const GaitPlan& plan, double t, Vec3* root, Quat* local) {
    const GaitParams& g = plan.params();
    GaitPlan::Pelvis pelvis = plan.pelvis(t);
    *root = pelvis.position;
    local[kHips] = pelvis.rotation;

    // Spine: lean the chest to the style's angle, counter-rotate against the pelvis, keep the
    // shoulders more level than the hips.
    const std::array<double, 3> share = {0.3, 0.35, 0.35};
    double spine_pitch = g.trunk_lean - pelvis.pitch;
    double spine_yaw = -(1 + g.trunk_counter) * pelvis.yaw_swing;
    double spine_roll = -0.7 * pelvis.roll_swing;
    Quat chest_world = pelvis.rotation;
    for (int i = 0; i < 3; ++i) {
        double f = share[static_cast<size_t>(i)];
        Quat q = rot_y(spine_yaw * f) * rot_x(spine_pitch * f) * rot_z(spine_roll * f);
        local[kSpine + i] = q;
        chest_world = chest_world * q;
    }

    // Head: level-ish gaze along the path whatever the chest does, plus the style's pitch.
    double phi = plan.phase(t);
    double heading = plan.heading(t);
    double nod = g.head_nod * std::cos(4 * kPi * phi);
    Quat head_world = rot_y(heading) * rot_x(g.head_pitch + nod);
    Quat neck_correction = motion::conjugate(chest_world) * head_world;
    local[kNeck] = motion::slerp(Quat::identity(), neck_correction, 0.45);
    local[kHead] = motion::conjugate(chest_world * local[kNeck]) * head_world;

    // Arms: hang under gravity in the chest's heading, swing against the same-side leg.
    double chest_heading = motion::split_heading(chest_world).heading;
    for (int side : {kSideLeft, kSideRight}) {
        double mirror = side == kSideLeft ? 1.0 : -1.0;
        int clavicle = side == kSideLeft ? kLeftShoulder : kRightShoulder;
        double leg_phase = phi + (side == kSideLeft ? 0.0 : 0.5);
        // Left arm is furthest back at left heel strike (phase 0); it lags the leg a little.
        double swing = -std::cos(2 * kPi * (leg_phase - 0.04));
        local[clavicle] = rot_z(mirror * g.shrug);
        Quat clavicle_world = chest_world * local[clavicle];
        double flexion = g.arm_forward + g.arm_swing * swing;
        Quat arm_world =
            rot_y(chest_heading) * rot_x(-flexion) * rot_z(-mirror * (kPi / 2 - g.arm_abduction));
        local[clavicle + 1] = motion::conjugate(clavicle_world) * arm_world;
        double elbow = g.elbow_flexion + g.elbow_swing * std::max(0.0, swing);
        local[clavicle + 2] = rot_y(-mirror * elbow);
        local[clavicle + 3] = rot_z(-mirror * radians(8));  // relaxed wrist
    }

    // Legs.
    Vec3 pelvis_front = motion::rotate(pelvis.rotation, {0, 0, 1});
    for (int side : {kSideLeft, kSideRight}) {
        double mirror = side == kSideLeft ? 1.0 : -1.0;
        int up_leg = side == kSideLeft ? kLeftUpLeg : kRightUpLeg;
        FootPose foot = plan.foot(side, t);
        Vec3 hip = pelvis.position +
                   motion::rotate(pelvis.rotation, {mirror * kHipHalfWidth, -kHipDrop, 0});
        Vec3 knee_front = motion::normalized(pelvis_front + heading_forward(foot.yaw));
        LegRotations leg = solve_leg(hip, pelvis.rotation, foot, knee_front);
        local[up_leg] = leg.up_leg;
        local[up_leg + 1] = leg.leg;
        local[up_leg + 2] = leg.foot;
        local[up_leg + 3] = leg.toe;
    }
}

motion::Joint make_joint(std::string name, int parent, Vec3 offset_cm, bool root = false) {
    motion::Joint j;
    j.name = std::move(name);
    j.parent = parent;
    j.offset = offset_cm * 0.01;
    using motion::Channel;
    if (root) {
        j.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                      Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
    } else {
        j.channels = {Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
    }
    return j;
}

}  // namespace

Status WalkOptions::validate() const {
    if (!is_style(style)) return style_means(style).status();
    if (!(fps >= 1 && fps <= 1000)) {
        return Status::invalid_argument("fps " + std::to_string(fps) +
                                        " is outside [1, 1000] frames per second");
    }
    if (frames < 0 || frames > 1'000'000) {
        return Status::invalid_argument("frames " + std::to_string(frames) +
                                        " is outside [0, 1000000] (0 picks 10-15 s)");
    }
    if (clip_index < 0) return Status::invalid_argument("clip index must be >= 0");
    return {};
}

motion::Skeleton synth_skeleton() {
    motion::Skeleton s;
    s.file_unit_in_metres = 0.01;
    auto& j = s.joints;
    j.push_back(make_joint("Hips", -1, {0, 0, 0}, /*root=*/true));
    j.push_back(make_joint("Spine", kHips, {0, 8, 0}));
    j.push_back(make_joint("Spine1", kSpine, {0, 11, 0}));
    j.push_back(make_joint("Spine2", kSpine1, {0, 11, 0}));
    j.push_back(make_joint("Neck", kSpine2, {0, 20, 0}));
    j.push_back(make_joint("Head", kNeck, {0, 10, 0}));
    j.back().end_site = Vec3{0, 17, 0} * 0.01;
    for (int side : {kSideLeft, kSideRight}) {
        double m = side == kSideLeft ? 1.0 : -1.0;
        std::string p = side == kSideLeft ? "Left" : "Right";
        int clavicle = static_cast<int>(j.size());
        j.push_back(make_joint(p + "Shoulder", kSpine2, {m * 3, 15, 0}));
        j.push_back(make_joint(p + "Arm", clavicle, {m * 14, 2, 0}));
        j.push_back(make_joint(p + "ForeArm", clavicle + 1, {m * 28, 0, 0}));
        j.push_back(make_joint(p + "Hand", clavicle + 2, {m * 25, 0, 0}));
        j.back().end_site = Vec3{m * 17, 0, 0} * 0.01;
    }
    for (int side : {kSideLeft, kSideRight}) {
        double m = side == kSideLeft ? 1.0 : -1.0;
        std::string p = side == kSideLeft ? "Left" : "Right";
        int up_leg = static_cast<int>(j.size());
        j.push_back(make_joint(p + "UpLeg", kHips, {m * kHipHalfWidth * 100, -kHipDrop * 100, 0}));
        j.push_back(make_joint(p + "Leg", up_leg, {0, -kThigh * 100, 0}));
        j.push_back(make_joint(p + "Foot", up_leg + 1, {0, -kShin * 100, 0}));
        j.push_back(make_joint(p + "ToeBase", up_leg + 2, kBallFromAnkle * 100));
        j.back().end_site = Vec3{0, 0, 6} * 0.01;
    }
    return s;
}

Result<Walk> generate_walk(const WalkOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    const uint64_t clip = static_cast<uint64_t>(options.clip_index);
    Rng path_rng(mix_seed(mix_seed(options.seed, clip), fnv1a("path")));
    Rng style_rng(mix_seed(mix_seed(options.seed, clip), fnv1a(options.style)));

    Walk walk;
    SB_ASSIGN_OR_RETURN(walk.params, sample_style(options.style, style_rng));
    double drawn_duration = path_rng.uniform(10.0, 15.0);
    int frames = options.frames > 0
                     ? options.frames
                     : static_cast<int>(std::lround(drawn_duration * options.fps)) + 1;
    double duration = (frames - 1) / options.fps;
    GaitPlan plan(walk.params, build_path(path_rng, walk.params, duration));

    motion::Motion& m = walk.motion;
    m.skeleton = synth_skeleton();
    m.fps = options.fps;
    m.root_position.resize(static_cast<size_t>(frames));
    m.local_rotation.assign(static_cast<size_t>(frames) * kJointCount, Quat::identity());
    for (int f = 0; f < frames; ++f) {
        double t = f / options.fps;
        pose_frame(plan, t, &m.root_position[static_cast<size_t>(f)],
                   &m.local_rotation[static_cast<size_t>(f) * kJointCount]);
    }
    motion::make_sign_continuous(m);
    SB_RETURN_IF_ERROR(m.validate());
    return walk;
}

std::string clip_file_name(const std::string& style, int clip_index) {
    char index[16];
    std::snprintf(index, sizeof(index), "%03d", clip_index);
    return style + "_" + index + ".bvh";
}

}  // namespace sb::synth
