#pragma once

#include <string>
#include <vector>

#include "common/motion/motion.h"
#include "common/motion/skeleton.h"
#include "common/util/json.h"
#include "common/util/status.h"

// The per-frame motion features x and condition c a style model learns from.
//
// Features x, per frame, F = 7 + 6 (J - 1) + K float32 values, in this order:
//   [0, 1)        root_height        root (joint 0) height above y = 0, metres
//   [1, 7)        root_tilt_6d       root orientation without its heading (6D, see rotation.h)
//   [7, 7+6(J-1)) joint_rotation_6d  local rotation of joints 1..J-1 in skeleton order, 6D each
//   [.., F)       foot_contact       1 when contact joint k is on the ground, else 0 (K joints)
// The first three ranges are "motion" channels, the last one "contact" channels.
// Condition c, per frame, C = 3 float32 values (units per second, whatever the frame rate):
//   [0, 2)  root_velocity  root's planar velocity (x, z) in its own heading frame, m/s:
//                          (p[t+1] - p[t]) * fps rotated by -heading[t] about +Y
//   [2, 3)  yaw_rate       (heading[t+1] - heading[t]) * fps, wrapped, rad/s
// The last frame repeats the previous frame's condition (a one-frame motion has zeros).
// Heading is the rotation of the root about +Y (see split_heading); decoding integrates the
// condition from EncodedMotion::start, so features + condition + start give back the motion on
// its skeleton (to float32 rounding: joint positions within 1 mm, root path within 1 cm).
//
// Contact: joint k touches the ground at frame t when its speed is below contact_speed and its
// height is within contact_height of its lowest height in the encoded motion (floors need not be
// at y = 0). Contact joints are found by name (find_contact_joints) unless given.
namespace sb::motion {

constexpr int kFeatureLayoutVersion = 1;
constexpr int kConditionDim = 3;

// A named range of channels [begin, end).
struct ChannelRange {
    std::string name;  // "root_height", "root_tilt_6d", "joint_rotation_6d", "foot_contact", ...
    int begin = 0;
    int end = 0;
    bool contact = false;  // foot-contact flags (0/1) rather than motion values
    std::string unit;      // "m", "6d", "flag", "m/s", "rad/s"

    bool operator==(const ChannelRange&) const = default;
};

// Everything that fixes what a feature vector means: the skeleton it was computed on, the frame
// rate, the contact joints and thresholds, and the channel ranges. Written into every model's
// manifest; two models can be bridged only if their layouts are compatible (describe_difference
// returns an empty string).
struct FeatureLayout {
    int version = kFeatureLayoutVersion;
    double fps = 30;                          // frame rate the features are computed at
    Skeleton skeleton;                        // reference skeleton (no static roots), metres
    std::vector<std::string> contact_joints;  // names, in contact-channel order
    double contact_speed = 0.3;               // m/s: slower counts as a possible contact
    double contact_height = 0.05;             // m above the joint's lowest height in the motion
    std::vector<ChannelRange> features;       // ranges covering [0, F)
    std::vector<ChannelRange> condition;      // ranges covering [0, C)

    int joints() const { return skeleton.size(); }
    int feature_dim() const;    // F
    int condition_dim() const;  // C
    // Indices of contact joints in the skeleton (same order as contact_joints).
    std::vector<int> contact_indices() const;
    // true for each of the F feature channels that is a contact flag.
    std::vector<bool> contact_mask() const;
    const ChannelRange* find_range(std::string_view name) const;

    // Canonical JSON (for the manifest) and its strict reader (unknown fields, wrong types,
    // ranges inconsistent with the skeleton: all refused with the field named).
    json::Value to_json() const;
    static Result<FeatureLayout> from_json(const json::Value& value);

    bool operator==(const FeatureLayout&) const = default;
};

// Empty when a and b describe the same features (same joint names and parents in the same
// order, compatible rest pose, same contact joints and thresholds, same fps and ranges);
// otherwise the first difference in words: "joint 7 is 'LeftKnee' in A and 'LeftLeg' in B".
// `in_a` / `in_b` name the two sides in the message ("model 'walk'", "first.bvh").
std::string describe_difference(const FeatureLayout& a, const FeatureLayout& b,
                                const std::string& in_a = "A", const std::string& in_b = "B");
// Same for skeletons: names and parents must match exactly; offsets may differ as they do
// between actors (bone lengths within a factor of 1.5, directions within 25 degrees, offsets
// shorter than 2 cm within 2 cm).
std::string describe_skeleton_difference(const Skeleton& a, const Skeleton& b,
                                         const std::string& in_a = "A",
                                         const std::string& in_b = "B");

// How features are made from a skeleton.
struct FeatureOptions {
    double fps = 30;                          // frames per second of encoded motions
    std::vector<std::string> contact_joints;  // empty: find_contact_joints(skeleton)
    double contact_speed = 0.3;               // m/s
    double contact_height = 0.05;             // m
    Status validate() const;
};

// Foot joints by name, in any naming convention of real rigs (LeftFoot, l_foot, LeftAnkle,
// lToe, mixamorig:LeftToeBase, "Bip01 L Foot", foot.L, ...): for each side the first foot/ankle
// joint and the first toe joint (or, without a toe, a second foot joint below the first, as
// SMPL's left_ankle -> left_foot), ordered left foot, left toe, right foot, right toe (missing
// ones left out). InvalidArgument naming the joints it saw when neither side has a foot; pass
// FeatureOptions::contact_joints for rigs with other names.
Result<std::vector<int>> find_contact_joints(const Skeleton& skeleton);

Result<FeatureLayout> make_layout(const Skeleton& skeleton, const FeatureOptions& options = {});

// Where decoding starts: the root's planar position and heading at frame 0.
struct StartPose {
    double x = 0;        // metres
    double z = 0;        // metres
    double heading = 0;  // radians about +Y

    bool operator==(const StartPose&) const = default;
};

struct EncodedMotion {
    int frames = 0;                // T
    std::vector<float> features;   // [T * F] float32, raw units (see the header comment)
    std::vector<float> condition;  // [T * C] float32, raw units
    StartPose start;
};

// Encodes a motion that is already at layout.fps and whose skeleton has the layout's joint
// names and parents (InvalidArgument otherwise, with the difference).
Result<EncodedMotion> encode_motion(const FeatureLayout& layout, const Motion& motion);
// The motion described by features, condition and start pose, on `skeleton` (which must have
// the layout's joint names and parents; its offsets and static roots are used). Contact
// channels are not needed to decode. fps = layout.fps.
Result<Motion> decode_motion(const FeatureLayout& layout, const EncodedMotion& encoded,
                             const Skeleton& skeleton);
// decode_motion on the layout's reference skeleton.
Result<Motion> decode_motion(const FeatureLayout& layout, const EncodedMotion& encoded);

}  // namespace sb::motion
