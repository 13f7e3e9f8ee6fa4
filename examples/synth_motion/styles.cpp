#include "examples/synth_motion/styles.h"

#include <algorithm>
#include <cmath>

#include "common/motion/rotation.h"

namespace sb::synth {
namespace {

using motion::radians;

struct StyleSpec {
    StyleInfo info;
    GaitParams mean;
};

std::vector<StyleSpec> make_specs() {
    std::vector<StyleSpec> specs;
    {
        GaitParams p;  // the defaults are an ordinary relaxed walk
        specs.push_back(
            {{"neutral", "ordinary relaxed walk: moderate speed, arm swing and bounce"}, p});
    }
    {
        GaitParams p;
        p.speed = 1.3;
        p.cadence = 106;
        p.crouch = 0.0;
        p.bounce = 0.04;
        p.sway = 0.02;
        p.trunk_lean = radians(-7);
        p.head_pitch = radians(-12);
        p.pelvis_tilt = radians(0);
        p.pelvis_yaw = radians(6);
        p.pelvis_roll = radians(3);
        p.trunk_counter = 1.0;
        p.arm_swing = radians(32);
        p.arm_abduction = radians(16);
        p.arm_forward = radians(0);
        p.elbow_flexion = radians(10);
        p.elbow_swing = radians(8);
        p.shrug = radians(-4);
        p.step_width = 0.15;
        p.toe_out = radians(14);
        p.foot_clearance = 0.10;
        p.heel_strike = radians(18);
        p.toe_off = radians(45);
        specs.push_back(
            {{"proud", "upright, chest out and chin up, long strides, wide arm swing"}, p});
    }
    {
        GaitParams p;
        p.speed = 0.75;
        p.cadence = 92;
        p.crouch = 0.20;
        p.bounce = 0.015;
        p.sway = 0.03;
        p.trunk_lean = radians(30);
        p.head_pitch = radians(-5);
        p.pelvis_tilt = radians(16);
        p.pelvis_yaw = radians(4);
        p.pelvis_roll = radians(2);
        p.trunk_counter = 0.5;
        p.arm_swing = radians(8);
        p.arm_abduction = radians(22);
        p.arm_forward = radians(28);
        p.elbow_flexion = radians(75);
        p.elbow_swing = radians(10);
        p.shrug = radians(10);
        p.step_width = 0.20;
        p.toe_out = radians(10);
        p.foot_clearance = 0.11;
        p.heel_strike = radians(4);
        p.toe_off = radians(32);
        p.stance_fraction = 0.68;
        specs.push_back({{"sneaky",
                          "crouched and leaning forward, bent knees, hands held in "
                          "front, slow careful steps"},
                         p});
    }
    {
        GaitParams p;
        p.speed = 0.65;
        p.cadence = 88;
        p.crouch = 0.05;
        p.bounce = 0.012;
        p.sway = 0.04;
        p.trunk_lean = radians(16);
        p.head_pitch = radians(24);
        p.head_nod = radians(4);
        p.pelvis_tilt = radians(8);
        p.pelvis_yaw = radians(3);
        p.pelvis_roll = radians(3);
        p.trunk_counter = 0.3;
        p.arm_swing = radians(6);
        p.arm_abduction = radians(5);
        p.arm_forward = radians(2);
        p.elbow_flexion = radians(14);
        p.elbow_swing = radians(4);
        p.shrug = radians(-3);
        p.step_width = 0.15;
        p.toe_out = radians(10);
        p.foot_clearance = 0.035;
        p.heel_strike = radians(4);
        p.toe_off = radians(20);
        p.stance_fraction = 0.68;
        specs.push_back({{"tired",
                          "slow shuffle, stooped with the head hanging, arms limp, "
                          "feet barely lifted"},
                         p});
    }
    {
        GaitParams p;
        p.speed = 1.5;
        p.cadence = 132;
        p.crouch = 0.05;
        p.bounce = 0.11;  // sinks deep at double support, springs up to a straight leg
        p.sway = 0.02;
        p.trunk_lean = radians(0);
        p.head_pitch = radians(-6);
        p.head_nod = radians(3);
        p.pelvis_tilt = radians(3);
        p.pelvis_yaw = radians(7);
        p.pelvis_roll = radians(5);
        p.trunk_counter = 1.0;
        p.arm_swing = radians(40);
        p.arm_abduction = radians(14);
        p.arm_forward = radians(12);
        p.elbow_flexion = radians(55);
        p.elbow_swing = radians(25);
        p.shrug = radians(4);
        p.step_width = 0.10;
        p.toe_out = radians(4);
        p.foot_clearance = 0.14;
        p.heel_strike = radians(8);
        p.toe_off = radians(55);
        p.stance_fraction = 0.56;
        specs.push_back({{"happy",
                          "quick bouncy steps, big arm swing with bent elbows, springy "
                          "push-off"},
                         p});
    }
    {
        GaitParams p;
        p.speed = 1.0;
        p.cadence = 104;
        p.crouch = 0.0;
        p.bounce = 0.0;
        p.sway = 0.045;
        p.trunk_lean = radians(0);
        p.head_pitch = radians(0);
        p.pelvis_tilt = radians(0);
        p.pelvis_yaw = radians(1);
        p.pelvis_roll = radians(-7);
        p.trunk_counter = 0.0;
        p.arm_swing = radians(4);
        p.arm_abduction = radians(4);
        p.arm_forward = radians(0);
        p.elbow_flexion = radians(4);
        p.elbow_swing = radians(0);
        p.step_width = 0.14;
        p.toe_out = radians(0);
        p.foot_clearance = 0.04;
        p.circumduction = 0.05;
        p.heel_strike = radians(3);
        p.toe_off = radians(12);
        p.stance_fraction = 0.54;  // short double support, as in a compass gait
        specs.push_back({{"stiff",
                          "straight-legged and rigid: knees barely bend, feet swing "
                          "outward, arms hang still"},
                         p});
    }
    return specs;
}

const std::vector<StyleSpec>& specs() {
    static const std::vector<StyleSpec> kSpecs = make_specs();
    return kSpecs;
}

const StyleSpec* find_spec(std::string_view name) {
    for (const StyleSpec& s : specs()) {
        if (s.info.name == name) return &s;
    }
    return nullptr;
}

// mean + sd * n with n a standard normal clamped to [-2, 2]; sd = relative * |mean| + absolute.
double jitter(Rng& rng, double mean, double relative, double absolute) {
    double n = std::clamp(rng.normal(), -2.0, 2.0);
    return mean + (relative * std::abs(mean) + absolute) * n;
}

}  // namespace

const std::vector<StyleInfo>& styles() {
    static const std::vector<StyleInfo> kInfos = [] {
        std::vector<StyleInfo> infos;
        for (const StyleSpec& s : specs()) infos.push_back(s.info);
        return infos;
    }();
    return kInfos;
}

std::string describe_styles() {
    std::string out;
    for (const StyleInfo& s : styles()) {
        std::string name = s.name;
        name.resize(10, ' ');
        out += "  " + name + s.description + "\n";
    }
    return out;
}

bool is_style(std::string_view name) { return find_spec(name) != nullptr; }

Result<GaitParams> style_means(std::string_view name) {
    const StyleSpec* spec = find_spec(name);
    if (spec == nullptr) {
        std::string known;
        for (const StyleInfo& s : styles()) known += (known.empty() ? "" : ", ") + s.name;
        return Status::not_found("unknown style '" + std::string(name) + "' (known: " + known +
                                 ")");
    }
    return spec->mean;
}

Result<GaitParams> sample_style(std::string_view name, Rng& rng) {
    SB_ASSIGN_OR_RETURN(GaitParams m, style_means(name));
    GaitParams p;
    p.speed = jitter(rng, m.speed, 0.06, 0.0);
    p.cadence = jitter(rng, m.cadence, 0.04, 0.0);
    p.crouch = std::max(0.0, jitter(rng, m.crouch, 0.08, 0.004));
    p.bounce = std::max(0.0, jitter(rng, m.bounce, 0.1, 0.002));
    p.sway = std::max(0.0, jitter(rng, m.sway, 0.1, 0.002));
    p.trunk_lean = jitter(rng, m.trunk_lean, 0.08, radians(1.0));
    p.head_pitch = jitter(rng, m.head_pitch, 0.08, radians(1.5));
    p.head_nod = std::max(0.0, jitter(rng, m.head_nod, 0.15, 0.0));
    p.pelvis_tilt = jitter(rng, m.pelvis_tilt, 0.1, radians(1.0));
    p.pelvis_yaw = std::max(0.0, jitter(rng, m.pelvis_yaw, 0.1, radians(0.3)));
    p.pelvis_roll = jitter(rng, m.pelvis_roll, 0.1, radians(0.3));
    p.trunk_counter = std::max(0.0, jitter(rng, m.trunk_counter, 0.1, 0.02));
    p.arm_swing = std::max(0.0, jitter(rng, m.arm_swing, 0.08, radians(0.5)));
    p.arm_abduction = std::max(0.0, jitter(rng, m.arm_abduction, 0.1, radians(1.0)));
    p.arm_forward = jitter(rng, m.arm_forward, 0.1, radians(1.0));
    p.elbow_flexion = std::max(0.0, jitter(rng, m.elbow_flexion, 0.08, radians(1.0)));
    p.elbow_swing = std::max(0.0, jitter(rng, m.elbow_swing, 0.1, radians(0.5)));
    p.shrug = jitter(rng, m.shrug, 0.1, radians(0.5));
    p.step_width = std::max(0.04, jitter(rng, m.step_width, 0.08, 0.0));
    p.toe_out = jitter(rng, m.toe_out, 0.1, radians(1.0));
    p.foot_clearance = std::max(0.015, jitter(rng, m.foot_clearance, 0.08, 0.0));
    p.circumduction = std::max(0.0, jitter(rng, m.circumduction, 0.1, 0.0));
    p.heel_strike = std::max(0.0, jitter(rng, m.heel_strike, 0.1, radians(0.5)));
    p.toe_off = std::max(0.0, jitter(rng, m.toe_off, 0.08, radians(1.0)));
    p.stance_fraction = std::clamp(jitter(rng, m.stance_fraction, 0.02, 0.0), 0.52, 0.75);
    return p;
}

}  // namespace sb::synth
