#pragma once

#include <string>
#include <vector>

#include "common/motion/motion.h"
#include "common/util/json.h"
#include "common/util/status.h"

// A few interpretable numbers that tell walking styles apart, computed from a motion's forward
// kinematics: what the synthetic styles differ in (styles.h), so generated or transferred
// motions can be judged against a style numerically ("is this sample recognisably sneaky?").
//
// Works on any skeleton with the usual joint names: Hips, Neck, Head, Left/Right UpLeg, Leg,
// Foot, ToeBase, Arm, ForeArm, Hand (the synthetic rig and Mixamo-style rigs). The heading comes
// from the hip joints, averaged over one second, so it needs no root-orientation convention.
namespace sb::synth {

struct StyleStats {
    int frames = 0;
    double speed = 0;          // m/s, mean horizontal root speed
    double cadence = 0;        // steps per minute (feet passing each other); 0 if < 2 steps
    double step_length = 0;    // m, speed / steps per second; 0 without a cadence
    double knee_flexion = 0;   // degrees, mean over frames and both legs (0 = straight leg)
    double knee_peak = 0;      // degrees, 95th percentile of knee flexion (the swing knee)
    double arm_swing = 0;      // degrees, half the 5-95 % range of upper-arm pitch, both arms
    double elbow_flexion = 0;  // degrees, mean over frames and both arms
    double bounce = 0;         // metres, 5-95 % range of the root height around its 1 s mean
    double trunk_lean = 0;     // degrees, hips-to-neck line from vertical, + forward
    double head_height = 0;    // metres, mean height of the Head joint above y = 0
    double foot_lift = 0;      // metres, 95th percentile of ankle height above its lowest level
    double foot_sliding = 0;   // m/s, mean horizontal speed of the foot joint bearing the
                               // contact (ankle or ball, the lower) while within 1 cm of the floor

    json::Value to_json() const;
};

// NotFound naming the missing joint when the skeleton lacks one of the names above;
// InvalidArgument for motions shorter than one second.
Result<StyleStats> compute_style_stats(const motion::Motion& motion);

// Mean of each field over several motions (frames summed).
StyleStats mean_stats(const std::vector<StyleStats>& stats);

// Header and one row per entry of a fixed-width table, for people.
std::string stats_table_header();
std::string stats_table_row(const std::string& label, const StyleStats& stats);

}  // namespace sb::synth
