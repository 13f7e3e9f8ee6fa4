#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "common/util/status.h"
#include "examples/synth_motion/random.h"

// The walking styles of the synthetic data: each is a distribution over gait parameters (every
// clip draws its own), with means far enough apart that the styles are told apart by the
// kinematic statistics of style_stats.h. Units: metres, seconds, radians.
namespace sb::synth {

struct GaitParams {
    double speed = 1.25;            // m/s, typical walking speed of the clip
    double cadence = 108;           // steps per minute at `speed`
    double crouch = 0.035;          // m, how much lower than standing the pelvis is carried
    double bounce = 0.03;           // m, wanted peak-to-peak vertical pelvis oscillation
    double sway = 0.025;            // m, lateral pelvis excursion toward the stance foot
    double trunk_lean = 0.07;       // rad, chest pitched forward (+) or back (-) from vertical
    double head_pitch = 0.05;       // rad, head pitched down (+) from level
    double head_nod = 0.0;          // rad, head nod amplitude, once per step
    double pelvis_tilt = 0.07;      // rad, anterior pelvic tilt
    double pelvis_yaw = 0.09;       // rad, pelvis rotation amplitude over a stride
    double pelvis_roll = 0.07;      // rad, swing-side hip drop (negative: hip hiking)
    double trunk_counter = 0.8;     // chest counter-rotation against the pelvis, 0 = none
    double arm_swing = 0.35;        // rad, shoulder flexion amplitude
    double arm_abduction = 0.14;    // rad, upper arm away from the body
    double arm_forward = 0.05;      // rad, mean shoulder flexion (hands carried in front)
    double elbow_flexion = 0.31;    // rad, mean elbow flexion
    double elbow_swing = 0.2;       // rad, extra elbow flexion when the arm swings forward
    double shrug = 0.0;             // rad, clavicle elevation
    double step_width = 0.11;       // m, lateral distance between the feet
    double toe_out = 0.1;           // rad, foot pointing outward from the heading
    double foot_clearance = 0.09;   // m, swing ankle lift above the straight line
    double circumduction = 0.0;     // m, swing foot arcs outward (stiff knees)
    double heel_strike = 0.24;      // rad, toes up when the heel lands
    double toe_off = 0.79;          // rad, heel up at push-off (pivot on the ball)
    double stance_fraction = 0.62;  // part of a stride a foot is on the ground
};

struct StyleInfo {
    std::string name;
    std::string description;  // what a viewer sees, one line
};

// Every style, in a fixed order: neutral, proud, sneaky, tired, happy, stiff.
const std::vector<StyleInfo>& styles();
// One line per style, for --help and `--style list`.
std::string describe_styles();
bool is_style(std::string_view name);
// The mean parameters of a style; NotFound naming the known styles otherwise.
Result<GaitParams> style_means(std::string_view name);
// One clip's parameters: the style's means with per-parameter jitter (about 5-10 %, clamped
// at two standard deviations), so each style is a distribution that stays apart from the others.
Result<GaitParams> sample_style(std::string_view name, Rng& rng);

}  // namespace sb::synth
