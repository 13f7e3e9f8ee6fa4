#include "examples/synth_motion/style_stats.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "common/motion/rotation.h"

namespace sb::synth {
namespace {

using motion::Vec3;

double percentile(std::vector<double> values, double p) {
    if (values.empty()) return 0;
    std::sort(values.begin(), values.end());
    double f = p * static_cast<double>(values.size() - 1);
    size_t i = static_cast<size_t>(f);
    if (i + 1 >= values.size()) return values.back();
    double w = f - static_cast<double>(i);
    return values[i] * (1 - w) + values[i + 1] * w;
}

double mean(const std::vector<double>& values) {
    if (values.empty()) return 0;
    double sum = 0;
    for (double v : values) sum += v;
    return sum / static_cast<double>(values.size());
}

double angle_between(const Vec3& a, const Vec3& b) {
    double c = motion::dot(motion::normalized(a), motion::normalized(b));
    return std::acos(std::clamp(c, -1.0, 1.0));
}

// Centred moving average over `half` frames each side (shorter at the ends).
std::vector<double> moving_average(const std::vector<double>& v, int half) {
    std::vector<double> out(v.size());
    const long n = static_cast<long>(v.size());
    for (long i = 0; i < n; ++i) {
        long lo = std::max(0L, i - half), hi = std::min(n - 1, i + half);
        double sum = 0;
        for (long j = lo; j <= hi; ++j) sum += v[static_cast<size_t>(j)];
        out[static_cast<size_t>(i)] = sum / static_cast<double>(hi - lo + 1);
    }
    return out;
}

struct Joints {
    int hips, neck, head;
    std::array<int, 2> up_leg, leg, foot, toe, arm, fore_arm, hand;  // left, right
};

Result<Joints> find_joints(const motion::Skeleton& s) {
    Joints j{};
    Status missing;
    auto need = [&](const std::string& name) {
        int i = s.find(name);
        if (i < 0 && missing.ok()) {
            missing = Status::not_found("style statistics need a joint named '" + name +
                                        "' (the synthetic rig's names: Hips, Neck, Head, "
                                        "LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, LeftArm, "
                                        "LeftForeArm, LeftHand and the Right ones)");
        }
        return i;
    };
    j.hips = need("Hips");
    j.neck = need("Neck");
    j.head = need("Head");
    const std::array<std::string, 2> sides = {"Left", "Right"};
    for (size_t k = 0; k < 2; ++k) {
        j.up_leg[k] = need(sides[k] + "UpLeg");
        j.leg[k] = need(sides[k] + "Leg");
        j.foot[k] = need(sides[k] + "Foot");
        j.toe[k] = need(sides[k] + "ToeBase");
        j.arm[k] = need(sides[k] + "Arm");
        j.fore_arm[k] = need(sides[k] + "ForeArm");
        j.hand[k] = need(sides[k] + "Hand");
    }
    if (!missing.ok()) return missing;
    return j;
}

}  // namespace

Result<StyleStats> compute_style_stats(const motion::Motion& motion) {
    SB_RETURN_IF_ERROR(motion.validate());
    SB_ASSIGN_OR_RETURN(Joints jt, find_joints(motion.skeleton));
    const int frames = motion.frames();
    const int joints = motion.joints();
    if (motion.duration_s() < 1.0) {
        return Status::invalid_argument(
            "style statistics need at least one second of motion, got " + std::to_string(frames) +
            " frames at " + std::to_string(motion.fps) + " fps");
    }
    const std::vector<Vec3> world = motion::forward_kinematics(motion);
    auto at = [&](int f, int j) -> const Vec3& {
        return world[static_cast<size_t>(f) * static_cast<size_t>(joints) + static_cast<size_t>(j)];
    };
    const int one_second = std::max(1, static_cast<int>(std::lround(motion.fps)));

    // Facing direction from the hip joints (left-to-right line crossed with up), averaged over
    // a second so the pelvis' own rotation within a stride does not count.
    std::vector<Vec3> facing(static_cast<size_t>(frames));
    {
        std::vector<double> fx(static_cast<size_t>(frames)), fz(static_cast<size_t>(frames));
        for (int f = 0; f < frames; ++f) {
            Vec3 left = at(f, jt.up_leg[0]) - at(f, jt.up_leg[1]);
            Vec3 forward = motion::normalized(motion::cross(left, {0, 1, 0}));
            fx[static_cast<size_t>(f)] = forward.x;
            fz[static_cast<size_t>(f)] = forward.z;
        }
        fx = moving_average(fx, one_second / 2);
        fz = moving_average(fz, one_second / 2);
        for (size_t f = 0; f < facing.size(); ++f) {
            facing[f] = motion::normalized(Vec3{fx[f], 0, fz[f]});
        }
    }

    StyleStats s;
    s.frames = frames;
    std::vector<double> knee, elbow, lean, head, root_height;
    std::array<std::vector<double>, 2> arm_pitch, ankle_height;
    std::vector<double> separation;  // left ankle ahead of right, along the facing direction
    double path = 0;
    for (int f = 0; f < frames; ++f) {
        const Vec3& fwd = facing[static_cast<size_t>(f)];
        for (size_t k = 0; k < 2; ++k) {
            knee.push_back(angle_between(at(f, jt.leg[k]) - at(f, jt.up_leg[k]),
                                         at(f, jt.foot[k]) - at(f, jt.leg[k])));
            Vec3 upper = at(f, jt.fore_arm[k]) - at(f, jt.arm[k]);
            elbow.push_back(angle_between(upper, at(f, jt.hand[k]) - at(f, jt.fore_arm[k])));
            arm_pitch[k].push_back(std::atan2(motion::dot(upper, fwd), -upper.y));
            ankle_height[k].push_back(at(f, jt.foot[k]).y);
        }
        Vec3 trunk = at(f, jt.neck) - at(f, jt.hips);
        lean.push_back(std::atan2(motion::dot(trunk, fwd), trunk.y));
        head.push_back(at(f, jt.head).y);
        root_height.push_back(motion.root_position[static_cast<size_t>(f)].y);
        separation.push_back(motion::dot(at(f, jt.foot[0]) - at(f, jt.foot[1]), fwd));
        if (f > 0) {
            Vec3 step = motion.root_position[static_cast<size_t>(f)] -
                        motion.root_position[static_cast<size_t>(f - 1)];
            path += std::hypot(step.x, step.z);
        }
    }
    s.speed = path / motion.duration_s();
    s.knee_flexion = motion::degrees(mean(knee));
    s.knee_peak = motion::degrees(percentile(knee, 0.95));
    s.elbow_flexion = motion::degrees(mean(elbow));
    s.trunk_lean = motion::degrees(mean(lean));
    s.head_height = mean(head);
    for (size_t k = 0; k < 2; ++k) {
        s.arm_swing +=
            motion::degrees(percentile(arm_pitch[k], 0.95) - percentile(arm_pitch[k], 0.05)) /
            4;  // half range, mean of 2
        s.foot_lift += (percentile(ankle_height[k], 0.95) - percentile(ankle_height[k], 0.0)) / 2;
    }
    {
        std::vector<double> trend = moving_average(root_height, one_second / 2);
        std::vector<double> residual(root_height.size());
        for (size_t i = 0; i < residual.size(); ++i) residual[i] = root_height[i] - trend[i];
        s.bounce = percentile(residual, 0.95) - percentile(residual, 0.05);
    }
    {
        // A step is the feet passing each other: a sign change of their separation, with
        // hysteresis so that noise around zero does not count twice.
        std::vector<double> magnitude;
        for (double v : separation) magnitude.push_back(std::abs(v));
        double threshold = std::max(0.02, 0.25 * percentile(magnitude, 0.9));
        int state = 0, changes = 0, first = -1, last = -1;
        for (int f = 0; f < frames; ++f) {
            double v = separation[static_cast<size_t>(f)];
            int now = v > threshold ? 1 : (v < -threshold ? -1 : 0);
            if (now != 0 && now != state) {
                if (state != 0) {
                    ++changes;
                    if (first < 0) first = f;
                    last = f;
                }
                state = now;
            }
        }
        if (changes >= 2 && last > first) {
            s.cadence = (changes - 1) / ((last - first) / motion.fps) * 60.0;
            s.step_length = s.speed / (s.cadence / 60.0);
        }
    }
    {
        // Each foot stands on whichever of its joints (ankle, ball) is nearer its own lowest
        // level; while that joint stays within 1 cm of it, its horizontal speed is sliding.
        // Rolling over the heel or the ball moves the ankle a little and counts too.
        constexpr double kContactBand = 0.01;
        double sliding = 0;
        int pairs = 0;
        for (size_t k = 0; k < 2; ++k) {
            const std::array<int, 2> foot_joints = {jt.foot[k], jt.toe[k]};
            std::array<double, 2> floor{};
            for (size_t i = 0; i < 2; ++i) {
                std::vector<double> height;
                for (int f = 0; f < frames; ++f) height.push_back(at(f, foot_joints[i]).y);
                floor[i] = percentile(height, 0.02);
            }
            for (int f = 0; f + 1 < frames; ++f) {
                auto lift = [&](int frame, size_t i) {
                    return at(frame, foot_joints[i]).y - floor[i];
                };
                size_t i = lift(f, 0) <= lift(f, 1) ? 0 : 1;
                if (lift(f, i) > kContactBand || lift(f + 1, i) > kContactBand) continue;
                Vec3 d = at(f + 1, foot_joints[i]) - at(f, foot_joints[i]);
                sliding += std::hypot(d.x, d.z) * motion.fps;
                ++pairs;
            }
        }
        s.foot_sliding = pairs > 0 ? sliding / pairs : 0;
    }
    return s;
}

json::Value StyleStats::to_json() const {
    json::Object o;
    o["frames"] = frames;
    o["speed_m_per_s"] = speed;
    o["cadence_steps_per_min"] = cadence;
    o["step_length_m"] = step_length;
    o["knee_flexion_deg"] = knee_flexion;
    o["knee_peak_deg"] = knee_peak;
    o["arm_swing_deg"] = arm_swing;
    o["elbow_flexion_deg"] = elbow_flexion;
    o["bounce_m"] = bounce;
    o["trunk_lean_deg"] = trunk_lean;
    o["head_height_m"] = head_height;
    o["foot_lift_m"] = foot_lift;
    o["foot_sliding_m_per_s"] = foot_sliding;
    return o;
}

StyleStats mean_stats(const std::vector<StyleStats>& stats) {
    StyleStats m;
    if (stats.empty()) return m;
    const double n = static_cast<double>(stats.size());
    for (const StyleStats& s : stats) {
        m.frames += s.frames;
        m.speed += s.speed / n;
        m.cadence += s.cadence / n;
        m.step_length += s.step_length / n;
        m.knee_flexion += s.knee_flexion / n;
        m.knee_peak += s.knee_peak / n;
        m.arm_swing += s.arm_swing / n;
        m.elbow_flexion += s.elbow_flexion / n;
        m.bounce += s.bounce / n;
        m.trunk_lean += s.trunk_lean / n;
        m.head_height += s.head_height / n;
        m.foot_lift += s.foot_lift / n;
        m.foot_sliding += s.foot_sliding / n;
    }
    return m;
}

std::string stats_table_header() {
    return "motion                speed  cadence  step  knee  knee   arm  elbow  bounce  lean  "
           "head  lift  slide\n"
           "                        m/s  step/min    m  mean  peak  swing  mean     cm   deg     "
           "m    cm   cm/s\n";
}

std::string stats_table_row(const std::string& label, const StyleStats& s) {
    char row[256];
    std::string name = label.size() > 20 ? label.substr(0, 20) : label;
    std::snprintf(row, sizeof(row),
                  "%-20s  %5.2f  %7.1f  %4.2f  %4.1f  %4.1f  %5.1f  %5.1f  %6.1f  %4.1f  %4.2f  "
                  "%4.1f  %5.2f\n",
                  name.c_str(), s.speed, s.cadence, s.step_length, s.knee_flexion, s.knee_peak,
                  s.arm_swing, s.elbow_flexion, s.bounce * 100, s.trunk_lean, s.head_height,
                  s.foot_lift * 100, s.foot_sliding * 100);
    return row;
}

}  // namespace sb::synth
