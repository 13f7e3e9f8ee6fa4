#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "common/motion/bvh_limits.h"
#include "common/motion/motion.h"
#include "common/util/fs.h"
#include "common/util/status.h"

// BVH (Biovision Hierarchy) in and out, for the files real motion-capture exports produce.
//
// What the reader accepts:
// - any joint hierarchy with one ROOT; per-joint channel order and count (0..6 channels,
//   rotation axes in any order, a subset of axes allowed); position channels on any joint
//   (they replace the OFFSET, per frame); End Site blocks; names with spaces or namespaces
//   ("mixamorig:Hips"); keywords in any letter case; CRLF or LF line ends; tabs; a UTF-8 BOM.
// - Euler angles in degrees as the file lists them; wrap-arounds (359 -> 1 degree) are harmless
//   because every frame becomes a quaternion at once, made sign-continuous over time.
// - lengths in metres, centimetres, millimetres, inches or CMU units: with LengthUnit::kAuto the
//   unit comes from the size of the first frame's rest pose (largest side of its bounding box,
//   a human's height or arm span): < 6 metres; < 45 CMU units (the CMU database's 1/0.45 inch,
//   as in its cgspeed conversions, where a person is 25-35 units tall); < 600 centimetres;
//   otherwise millimetres. Inches cannot be told from centimetres by size (a 70-unit figure is
//   an adult in inches or a child in centimetres): inch files need LengthUnit::kInches. Everything
//   in sb::motion is metres; Skeleton::file_unit_in_metres remembers the file's unit.
// - any up axis. BVH is Y up by convention, but Blender exports Z up and pose estimators write
//   -Y up. With UpAxis::kAuto the up axis is the direction from the feet to the head (joints
//   named *head*/*neck* and *foot*/*ankle*/*toe*, else the root), averaged over the frames: the
//   motion decides, since some exporters pose a Y-up rest skeleton in a Z-up world. Without
//   such joint names the file is taken as Y up. A file read with another up axis is turned
//   into a Y-up world (Skeleton::file_up remembers it; the writer turns it back).
// - more frame lines than 'Frames:' declares (Rokoko Studio writes one more): all are read, and
//   BvhReadInfo::notes says so. Fewer lines than declared is an error (a truncated file).
// - static roots: while the root has exactly one child joint and none of its channel values
//   change over the file (a "Reference" node above Hips), it is folded into that child and kept
//   in Skeleton::static_roots; the writer puts it back.
// Errors name the file, the line and the cause ("walk.bvh:212: expected 69 channel values,
// found 66 (truncated frame?)"). Memory is bounded by the file's real content and by the limits
// of BvhReadOptions (bvh_limits.h): nothing is sized from the declared frame count, lines are
// streamed, and the file size, the joints, the frame lines and joints x frame lines are capped,
// a declared count over them refused before any frame line is read.
namespace sb::motion {

enum class LengthUnit { kAuto, kMetres, kCentimetres, kMillimetres, kInches, kCmu };
constexpr double kCmuUnitInMetres = 0.0254 / 0.45;  // CMU mocap: 1/0.45 inch
// Metres per unit (0 for kAuto).
double metres_per_unit(LengthUnit unit);
// "auto", "m", "cm", "mm", "in", "cmu".
std::string_view length_unit_name(LengthUnit unit);
// The unit whose metres_per_unit is `metres` (kAuto when none is).
LengthUnit length_unit_from_metres(double metres);
// Parses the names above (any case; also "metres", "inches", ...); InvalidArgument listing them.
Result<LengthUnit> parse_length_unit(std::string_view text);

struct BvhReadOptions {
    LengthUnit unit = LengthUnit::kAuto;  // unit of the file's lengths; kAuto guesses (see above)
    UpAxis up = UpAxis::kAuto;            // the file's up axis; kAuto finds it (see above)
    uint64_t max_bytes = bvh_limits::kMaxBytes;            // refuse larger files (bytes)
    size_t max_line_bytes = bvh_limits::kMaxLineBytes;     // refuse longer lines (bytes)
    int max_joints = bvh_limits::kMaxJoints;               // refuse larger hierarchies (joints)
    int64_t max_frame_lines = bvh_limits::kMaxFrameLines;  // refuse longer motions (frame lines)
    // Refuse files whose joints x frame lines (what a parse stores) pass this (joint-frames).
    int64_t max_joint_frames = bvh_limits::kMaxJointFrames;
    bool fold_static_roots = true;  // fold constant roots into their only child
    // Called every bvh_limits::kInterruptLines lines while a file is read (empty: never); once it
    // returns an error (kCancelled: the client hung up; kTimeout: a deadline passed) the read
    // stops and returns that error, its code kept.
    std::function<Status()> interrupted;
};

// What the reader decided about a file, for reports (site_trainer inspect).
struct BvhReadInfo {
    LengthUnit unit = LengthUnit::kAuto;  // the unit used (never kAuto after a read)
    bool unit_detected = false;           // true when it was guessed (BvhReadOptions::unit kAuto)
    UpAxis up = UpAxis::kY;               // the up axis used
    bool up_detected = false;             // true when it was found (BvhReadOptions::up kAuto)
    int64_t frames_declared = 0;          // 'Frames:' of the file
    std::vector<std::string> notes;       // tolerated irregularities, e.g. extra frame lines
};

// Reads a BVH file. Errors are InvalidArgument "<path>:<line>: <cause>" for malformed content,
// NotFound / IoError for the file itself. `info`, when given, receives the reader's decisions.
Result<Motion> read_bvh(const std::filesystem::path& path, const BvhReadOptions& options = {},
                        BvhReadInfo* info = nullptr);
// Parses BVH text; `name_for_errors` prefixes every error message (usually the file name).
Result<Motion> parse_bvh(std::string_view text, std::string_view name_for_errors,
                         const BvhReadOptions& options = {}, BvhReadInfo* info = nullptr);

// Writes `motion` as BVH on its own skeleton, in the skeleton's file unit and up axis, rotations
// in each joint's channel order (degrees, continuous across frames: no 360-degree jumps). Static
// roots are written back above the root. A joint whose channels cannot hold its motion (a root
// without position channels that moves, a joint with fewer than three rotation channels that
// turns about a missing axis) gets the missing channels added. Values have 6 decimals (1e-6 degree,
// 1e-6 file units). Atomic: a crash leaves the old file or the new one. A motion is someone's:
// the file is the owner's alone unless `access` says otherwise (synthetic data).
Status write_bvh(const std::filesystem::path& path, const Motion& motion,
                 util::FileAccess access = util::FileAccess::kOwnerOnly);
// The BVH text write_bvh writes.
Result<std::string> format_bvh(const Motion& motion);

}  // namespace sb::motion
