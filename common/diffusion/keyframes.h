#pragma once

#include <cstddef>
#include <span>
#include <vector>

// Keyframes of a motion for KMCG and FPD: the salient poses, at local maxima of the summed joint
// acceleration (Yin et al., AAAI 2024, "Keyframe Manifold Constraint Gradients"). Deterministic:
// the same positions always give the same frames.
namespace sb::diffusion {

struct KeyframeOptions {
    double per_150_frames = 5.0;  // keyframes K per 150 frames (K = round(T * this / 150), >= 1)
    int min_gap = 15;             // minimum distance between two keyframes, frames (>= 1)
};

// Number of keyframes for a motion of `frames` frames: round(frames * per_150_frames / 150),
// at least 1, and no more than fit `min_gap` apart.
int keyframe_count(size_t frames, const KeyframeOptions& options);

// Summed joint acceleration per frame: s(t) = sum_j |p_j(t+1) - 2 p_j(t) + p_j(t-1)| * fps^2 for
// 1 <= t <= T-2, and 0 at the first and last frame (no second difference there).
//   positions: [T*J*3] double world joint positions (frame t, joint j, axis a at (t*J+j)*3+a).
// Invariant to a global translation of the motion.
std::vector<double> summed_joint_acceleration(std::span<const double> positions, size_t frames,
                                              size_t joints, double fps);

// Picks keyframe_count(T) frames, sorted ascending, pairwise at least min_gap apart:
//  1. candidates are the strict local maxima of `saliency` (s(t) > s(t-1) and s(t) >= s(t+1),
//     1 <= t <= T-2), taken greedily from the most salient (ties: the earlier frame), skipping
//     those closer than min_gap to one already taken;
//  2. when fewer than K remain, the frames are split into K equal blocks and each block without a
//     keyframe contributes its most salient frame that keeps the gap (ties: nearest the block's
//     centre). Fewer than K frames come back only if no frame keeps the gap.
std::vector<int> select_keyframes(std::span<const double> saliency, const KeyframeOptions& options);

}  // namespace sb::diffusion
