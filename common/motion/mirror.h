#pragma once

#include <string>
#include <vector>

#include "common/motion/motion.h"
#include "common/util/status.h"

// Left-right mirror images of motions, for training-data augmentation: a walk whose left foot
// leads becomes the same walk with the right foot leading, on the same skeleton.
//
// The world is reflected across its YZ plane (x -> -x; Y stays up). Joint j of the mirror image
// moves as its partner p(j) moved (LeftFoot as RightFoot, a central joint as itself), so every
// world joint position of the image is the reflection of the partner's:
//   P'_j(t) = S P_p(j)(t),  S = diag(-1, 1, 1).
// A BVH rig's joint frames are arbitrary (a Maya export's rest pose is rarely a standing pose),
// so each joint j carries its own local reflection M_j that maps its partner's child offsets onto
// its own (M_j o_p(c) = o_c): one of the three axis
// reflections, or the negation of all three axes (how "mirror behaviour" rigs such as
// Bandai-Namco's orient their right side). The image's rotations are then
//   W'_j = S W_p(j) M_j (world),  L'_j = M_parent(j) L_p(j) M_j (local; M_parent(root) = S),
// proper rotations because each is a rotation between two reflections. When the offsets leave
// more than one reflection possible (a joint with one central child, a leaf), the one that keeps
// the joint's own rotations closest to the original motion's is taken; positions do not depend on
// that choice. A joint and its partner share M, so mirroring twice gives the motion back.
namespace sb::motion {

struct MirrorMap {
    std::vector<int> partner;  // [J]: the joint whose motion joint j takes (itself when central)
    std::vector<int> axis;     // [J]: M_j negates local axis 0, 1 or 2, or (3) all three
    int pairs = 0;             // left/right pairs found
    // Sum over joints of how far the chosen reflections miss the offsets, metres: 0 for an exactly
    // symmetric rig, and a bound on how far any image joint is from its partner's reflection.
    double misfit_m = 0;
};

// The name of `name`'s other side ("LeftArm" -> "RightArm", "Foot_L" -> "Foot_R", "l_hip" ->
// "r_hip"), or `name` itself when it names no side.
std::string other_side_name(const std::string& name);

// The mirror map of `skeleton`, with `motion` (on that skeleton) breaking ties between
// reflections. InvalidArgument, naming the joint, when a joint names a side whose partner is
// missing, when a pair's subtrees differ, when no axis reflection maps a partner's offsets onto a
// joint's (an asymmetric rig; tolerance 2 mm per offset + 15 % of their lengths: real rigs' spines
// and necks lean a few mm to one side), or when the rig has no pair.
Result<MirrorMap> make_mirror_map(const Motion& motion);

// The mirror image of `motion` on the same skeleton, by `map` (make_mirror_map of a motion on
// this skeleton). InvalidArgument when the map does not fit the skeleton.
Result<Motion> mirror_motion(const Motion& motion, const MirrorMap& map);
// make_mirror_map + mirror_motion.
Result<Motion> mirror_motion(const Motion& motion);

}  // namespace sb::motion
