#pragma once

#include <cstddef>
#include <span>
#include <vector>

#include "common/util/status.h"

// The evaluation metrics of the paper (Yin et al., AAAI 2024, section "Evaluation") and foot
// skating, over plain arrays so they do not depend on how a motion is stored:
//   positions: [T*J*3] double, world joint positions from forward kinematics, metres, Y up,
//              frame-major (frame t, joint j, axis a at (t*J + j)*3 + a).
namespace sb::metrics {

// Per-frame dynamics features for FMD: for frames t = 1 .. T-2, the speed |p(t+1) - p(t)| * fps
// (m/s) of every joint followed by its acceleration magnitude |p(t+1) - 2 p(t) + p(t-1)| * fps^2
// (m/s^2). Returns [(T-2) * 2J] rows of 2J values; empty when T < 3.
std::vector<double> dynamics_features(std::span<const double> positions, size_t frames,
                                      size_t joints, double fps);

// Body-frame positions for the body FMD: every non-root joint minus the root joint (joint 0) at
// the same frame, rotated by -heading[t] about +Y, so that where the motion goes and how fast
// (the path, which the transfer keeps from its source through the condition signal) drop out
// and how the body moves stays. `headings` [T] radians about +Y (the root's, see
// motion::split_heading). Returns [T * (J-1) * 3], frame-major like `positions`.
std::vector<double> body_frame_positions(std::span<const double> positions, size_t frames,
                                         size_t joints, std::span<const double> headings);

// Hip-centred poses for FPD: the positions of every joint minus the root joint's (joint 0) at
// each frame in `frames_of_interest` (the salient frames, see diffusion::select_keyframes).
// Returns [K * 3J] rows.
std::vector<double> hip_centred_poses(std::span<const double> positions, size_t frames,
                                      size_t joints, std::span<const int> frames_of_interest);

// The mean joint speed (m/s) and acceleration magnitude (m/s^2) over dynamics_features rows
// of 2J values (J speeds, then J accelerations): what tells a motion that is too slow from one
// that jitters. Zeros when there is no whole row.
struct MeanDynamics {
    double speed = 0;
    double acceleration = 0;
};
MeanDynamics mean_dynamics(std::span<const double> rows, size_t joints);

// The mean Euclidean distance between paired 3-D points (rows of x, y, z; the shorter input's
// points), in their unit: the evaluation's pose error between paired poses. 0 for no point.
double mean_point_distance(std::span<const double> a, std::span<const double> b);

// Mean per-frame L2 distance between two motions in the same standardized feature space:
// mean over frames t of ||a(t) - b(t)||_2, each [T*F]. The paper's cycle-consistency number is
// this divided by the clip length T (see CycleConsistency).
double mean_frame_l2(std::span<const float> a, std::span<const float> b, size_t frames,
                     size_t features);

// Foot skating: how fast feet slide while they should be planted. For each foot joint and frame,
// the horizontal speed (m/s, XZ plane) weighted by w = clamp(2 - 2^(h / H), 0, 1), where h is the
// foot's height above the lowest foot height of the motion and H = `height_threshold`: a foot on
// the ground counts fully, one at H or above not at all. Returns the mean over feet and
// frames 0 .. T-2 (m/s); 0 for fewer than 2 frames or no feet.
double foot_skating(std::span<const double> positions, size_t frames, size_t joints,
                    std::span<const int> foot_joints, double fps, double height_threshold = 0.05);

}  // namespace sb::metrics
