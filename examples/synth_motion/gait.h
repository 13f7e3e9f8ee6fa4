#pragma once

#include <cstdint>
#include <string>

#include "common/motion/motion.h"
#include "common/motion/skeleton.h"
#include "common/util/status.h"
#include "examples/synth_motion/styles.h"

// A procedural walking humanoid in one of the styles of styles.h: the content (a path with
// straight stretches, gentle and sharp curves and speed changes) comes from the seed and the
// clip index, the style from the style's parameter distribution. Footsteps are planned along the
// path and the legs are solved by two-bone IK from the pelvis to the planned feet, so stance feet
// stay planted (heel strike, flat foot, heel-off about the ball of the foot).
//
// Everything is a function of continuous time, so a clip at 120 fps and the same clip at 30 fps
// show the same motion at shared instants.
namespace sb::synth {

struct WalkOptions {
    std::string style = "neutral";  // one of styles()
    uint64_t seed = 1;              // with clip_index, fixes the path and the style draw
    int clip_index = 0;             // which clip of a data set (0, 1, ...)
    double fps = 30;                // frames per second of the output
    int frames = 0;                 // frames of the output; 0 draws a duration of 10-15 s

    Status validate() const;
};

struct Walk {
    motion::Motion motion;  // on synth_skeleton(), metres (written as centimetres)
    GaitParams params;      // the clip's draw from its style
};

// The rig of every synthetic motion: 22 joints (Hips with 6 channels, a 3-joint spine, neck,
// head, clavicles, arms, hands, legs and toes, five end sites), Y up, facing +Z in the rest
// pose (a T-pose), channel order Zrotation Xrotation Yrotation, file unit centimetres.
motion::Skeleton synth_skeleton();

// The same seed, clip index, style, fps and frames give the same motion, bit for bit.
// Paths depend only on (seed, clip_index): two styles generated with the same seed walk the
// same kind of route (scaled by their own speed), which gives paired content for evaluation.
Result<Walk> generate_walk(const WalkOptions& options);

// "<style>_<index>.bvh" with a 3-digit index, the names synth_motion writes.
std::string clip_file_name(const std::string& style, int clip_index);

}  // namespace sb::synth
