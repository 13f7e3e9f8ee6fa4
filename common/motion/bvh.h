#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "common/motion/motion.h"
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
// - lengths in metres, centimetres or millimetres: with LengthUnit::kAuto the unit comes from the
//   size of the first frame's pose (largest side of its bounding box: < 6 metres, < 600
//   centimetres, otherwise millimetres), so a human-sized figure is always read right. Everything
//   in sb::motion is metres; Skeleton::file_unit_in_metres remembers the file's unit.
// - a Y-up world (as BVH and Blender's BVH importer assume). Z-up files are read as they are.
// - static roots: while the root has exactly one child joint and none of its channel values
//   change over the file (a "Reference" node above Hips), it is folded into that child and kept
//   in Skeleton::static_roots; the writer puts it back.
// Errors name the file, the line and the cause ("walk.bvh:212: expected 69 channel values,
// found 66 (truncated frame?)"). Memory is bounded by the file's real content: nothing is sized
// from the declared frame count, lines are streamed, and the file size is capped.
namespace sb::motion {

enum class LengthUnit { kAuto, kMetres, kCentimetres, kMillimetres };

struct BvhReadOptions {
    LengthUnit unit = LengthUnit::kAuto;  // unit of the file's lengths; kAuto guesses (see above)
    uint64_t max_bytes = uint64_t{1} << 30;   // refuse larger files (1 GiB)
    size_t max_line_bytes = size_t{4} << 20;  // refuse longer lines (4 MiB: not a BVH file)
    int max_joints = 4096;                    // refuse larger hierarchies
    bool fold_static_roots = true;            // fold constant roots into their only child
};

// Reads a BVH file. Errors are InvalidArgument "<path>:<line>: <cause>" for malformed content,
// NotFound / IoError for the file itself.
Result<Motion> read_bvh(const std::filesystem::path& path, const BvhReadOptions& options = {});
// Parses BVH text; `name_for_errors` prefixes every error message (usually the file name).
Result<Motion> parse_bvh(std::string_view text, std::string_view name_for_errors,
                         const BvhReadOptions& options = {});

// Writes `motion` as BVH on its own skeleton, in the skeleton's file unit, rotations in each
// joint's channel order (degrees, continuous across frames: no 360-degree jumps). Static roots are
// written back above the root. A joint whose channels cannot hold its motion (a root without
// position channels that moves, a joint with fewer than three rotation channels that turns about
// a missing axis) gets the missing channels added. Values have 6 decimals (1e-6 degree, 1e-6
// file units). Atomic: a crash leaves the old file or the new one.
Status write_bvh(const std::filesystem::path& path, const Motion& motion);
// The BVH text write_bvh writes.
Result<std::string> format_bvh(const Motion& motion);

}  // namespace sb::motion
