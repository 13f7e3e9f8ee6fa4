#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/motion/rotation.h"
#include "common/util/status.h"

namespace sb::motion {

// One animation channel of a BVH joint, in the order the file lists them.
enum class Channel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };
std::string_view channel_name(Channel channel);  // "Xposition", as BVH spells it
bool is_position(Channel channel);
Axis channel_axis(Channel channel);

// One joint of a hierarchy. Offsets are in metres, whatever the unit of the file.
struct Joint {
    std::string name;
    int parent = -1;                // index into Skeleton::joints; -1 for the root
    Vec3 offset;                    // rest translation relative to the parent, metres
    std::vector<Channel> channels;  // as in the file (0..6, no channel twice)
    std::optional<Vec3> end_site;   // BVH "End Site" offset (metres) when the joint has one

    bool operator==(const Joint&) const = default;
};

// A joint above the real root whose channels never change (a "Reference" node exported above
// Hips, say). The reader folds it into the root and remembers it here, so that the writer can
// put it back and the file keeps the hierarchy it came with.
struct StaticRoot {
    Joint joint;       // name, offset, channels as in the file (parent -1 for the outermost)
    Vec3 translation;  // its constant translation (position channels or offset), metres
    Quat rotation;     // its constant rotation

    bool operator==(const StaticRoot&) const = default;
};

// Which world axis points up in a file. Everything in sb::motion is Y up; the reader turns a file
// whose up axis is another one (Blender exports are Z up, pose estimators write -Y up) into a
// Y-up motion by rotating the world about the origin, and the writer turns it back.
enum class UpAxis { kAuto, kY, kZ, kMinusY, kMinusZ, kX, kMinusX };
std::string_view up_axis_name(UpAxis up);  // "auto", "Y", "Z", "-Y", "-Z", "X", "-X"
// "auto", "y", "+y", "z", "-z", ... (any case); InvalidArgument naming the accepted values.
Result<UpAxis> parse_up_axis(std::string_view text);
// The rotation that takes a world with `up` up to the Y-up world (identity for kY and kAuto).
// Z up turns by -90 degrees about X, so a figure facing -Y (Blender's front) faces +Z.
Quat rotation_to_y_up(UpAxis up);

// A joint hierarchy. Invariant (checked by validate): joints[0] is the root, every other joint's
// parent comes before it, names are unique and non-empty.
struct Skeleton {
    std::vector<Joint> joints;
    // Metres per unit of the file it was read from (1 for metres, 0.01 for centimetres); the
    // writer writes back in that unit.
    double file_unit_in_metres = 1.0;
    // Up axis of the file it was read from (never kAuto); the writer writes back in that frame.
    UpAxis file_up = UpAxis::kY;
    // Constant ancestors removed by the reader, outermost first (usually empty).
    std::vector<StaticRoot> static_roots;

    int size() const { return static_cast<int>(joints.size()); }
    // Index of the joint named `name` (exact match), or -1.
    int find(std::string_view name) const;
    // Children of joint `index`, in order.
    std::vector<int> children(int index) const;
    // Number of channel values per frame when written as BVH (static roots included).
    int channel_count() const;
    Status validate() const;

    bool operator==(const Skeleton&) const = default;
};

// Positions of every joint in the rest pose (all rotations identity, root at the origin), metres.
std::vector<Vec3> rest_positions(const Skeleton& skeleton);

}  // namespace sb::motion
