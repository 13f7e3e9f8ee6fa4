#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/motion/bvh.h"
#include "common/motion/skeleton.h"
#include "common/util/status.h"

// How long a motion is, how many frames it becomes and whether it is on a model's skeleton,
// known without parsing its frame lines or resampling it: for refusing a motion by its size or
// its rig before the expensive work (the coordinator's transfer limits, local transfers).
namespace sb::motion {

// What a BVH text declares before its frame lines, and how many frame lines follow.
struct BvhHeader {
    int joints = 0;                        // joints of the hierarchy, static roots not folded
    std::vector<std::string> joint_names;  // [joints] as the file spells them, depth first
    std::vector<int> joint_parents;        // [joints] index of each joint's parent, -1 for ROOT
    int channels = 0;                      // channel values per frame line
    int64_t frames_declared = 0;           // 'Frames:' of the file
    int64_t frame_lines = 0;  // non-blank lines after 'Frame Time:': the frames parse_bvh reads
    double fps = 0;           // 1 / 'Frame Time:', snapped to an integer as parse_bvh does
    // The length parse_bvh's motion would have, frames / fps (seconds).
    double seconds() const { return fps > 0 ? static_cast<double>(frame_lines) / fps : 0.0; }
};

// The hierarchy, 'Frames:' and 'Frame Time:' of BVH text, checked as parse_bvh checks them (the
// same errors: fewer frame lines than declared, and the bounds of BvhReadOptions - joints, frame
// lines, joints x frame lines - included), and the frame lines counted but not parsed: a text
// parse_bvh accepts has frame_lines frames at fps. Linear in the text's size and allocation-free
// past the hierarchy (6.4 MB of 9600 frame lines: a scan, not a parse); a declared count over a
// bound is refused before any frame line is looked at, and the count stops at the bound.
Result<BvhHeader> read_bvh_header(std::string_view text, std::string_view name_for_errors,
                                  const BvhReadOptions& options = {});
// The same for a file, streamed (the file is never held whole): the errors of read_bvh.
Result<BvhHeader> read_bvh_header(const std::filesystem::path& path,
                                  const BvhReadOptions& options = {});

// Ok when the header's hierarchy is `skeleton`'s - the same joints, names and parents in the
// same order - give or take the constant joints above its root that parse_bvh folds into it (a
// "Reference" node above Hips: a chain of joints with one child each, Skeleton::static_roots).
// For refusing a transfer's motion on another rig before its frame lines are parsed or any
// model's weights are loaded: `skeleton` is the source model's (FeatureLayout::skeleton, from
// its manifest). InvalidArgument naming `in_model` ("model 'walk' v3") and the first difference;
// the message quotes the file's joint names (it is for the sender, not for a log).
Status check_header_skeleton(const BvhHeader& header, const Skeleton& skeleton,
                             std::string_view in_model);

// Frames of resample(m, fps_out) (motion.h) for a motion m of `frames` frames at `fps_in`,
// without the motion. 0 for no frames; both rates > 0.
int64_t resampled_frame_count(int64_t frames, double fps_in, double fps_out);

}  // namespace sb::motion
