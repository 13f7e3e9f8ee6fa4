#pragma once

#include <vector>

#include "common/motion/rotation.h"
#include "common/motion/skeleton.h"
#include "common/util/status.h"

namespace sb::motion {

// A motion on a skeleton, frame-major. Units: metres, radians (as quaternions), Y up.
//
// Each joint's local transform at frame t is translation * rotation, where translation is the
// joint's offset (or local_translation when present) and rotation is local_rotation[t * J + j];
// the root's translation is root_position[t] (the BVH position channels replace the offset).
struct Motion {
    Skeleton skeleton;
    double fps = 30;                   // frames per second
    std::vector<Vec3> root_position;   // [T] metres, world
    std::vector<Quat> local_rotation;  // [T * J] unit quaternions, sign-continuous over time
    // [T * J] metres, or empty. Only files with position channels on non-root joints fill it
    // (those channels replace the OFFSET per frame); entry (t, 0) is unused (root_position).
    std::vector<Vec3> local_translation;

    int frames() const { return static_cast<int>(root_position.size()); }
    int joints() const { return skeleton.size(); }
    const Quat& rotation(int frame, int joint) const {
        return local_rotation[static_cast<size_t>(frame) * skeleton.joints.size() +
                              static_cast<size_t>(joint)];
    }
    // Local translation of a non-root joint at a frame (offset or per-frame position channels).
    Vec3 translation(int frame, int joint) const;
    double duration_s() const { return frames() > 1 ? (frames() - 1) / fps : 0.0; }

    // Sizes agree, values finite, quaternions unit length, fps positive.
    Status validate() const;
};

// World positions of every joint at every frame: [T * J], metres.
std::vector<Vec3> forward_kinematics(const Motion& motion);
// World positions of one frame: [J].
std::vector<Vec3> forward_kinematics_frame(const Motion& motion, int frame);
// World rotations of one frame: [J].
std::vector<Quat> world_rotations_frame(const Motion& motion, int frame);

// The motion at `fps`: frame k is at time k / fps, for every instant inside the source's
// duration. Rotations by slerp between neighbouring source frames, root position and
// translations linearly. Never goes through Euler angles. InvalidArgument for fps <= 0.
Result<Motion> resample(const Motion& motion, double fps);

// How far apart two motions on the same skeleton are, frame by frame (for round-trip checks and
// `inspect --reconstruct`).
struct MotionError {
    double joint_mean_mm = 0;  // hip-relative joint positions (joint minus root, world axes)
    double joint_max_mm = 0;
    double root_mean_cm = 0;  // root position (the path and the height)
    double root_max_cm = 0;
};
// InvalidArgument unless both have the same frame and joint counts.
Result<MotionError> measure_motion_error(const Motion& a, const Motion& b);

// Makes every joint's quaternions sign-continuous over time (q_t . q_{t-1} >= 0), in place.
void make_sign_continuous(Motion& motion);

}  // namespace sb::motion
