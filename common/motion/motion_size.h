#pragma once

#include <cstdint>
#include <string_view>

#include "common/motion/bvh.h"
#include "common/util/status.h"

// How long a motion is and how many frames it becomes, known without parsing its frame lines
// or resampling it: for refusing a motion by its size before the expensive work (the
// coordinator's transfer limits).
namespace sb::motion {

// What a BVH text declares before its frame lines, and how many frame lines follow.
struct BvhHeader {
    int joints = 0;               // joints of the hierarchy, static roots not folded
    int channels = 0;             // channel values per frame line
    int64_t frames_declared = 0;  // 'Frames:' of the file
    int64_t frame_lines = 0;      // non-blank lines after 'Frame Time:': the frames parse_bvh reads
    double fps = 0;               // 1 / 'Frame Time:', snapped to an integer as parse_bvh does
    // The length parse_bvh's motion would have, frames / fps (seconds).
    double seconds() const { return fps > 0 ? static_cast<double>(frame_lines) / fps : 0.0; }
};

// The hierarchy, 'Frames:' and 'Frame Time:' of BVH text, checked as parse_bvh checks them (the
// same errors, fewer frame lines than declared included), and the frame lines counted but not
// parsed: a text parse_bvh accepts has frame_lines frames at fps. Linear in the text's size and
// allocation-free past the hierarchy (6.4 MB of 9600 frame lines: a scan, not a parse).
Result<BvhHeader> read_bvh_header(std::string_view text, std::string_view name_for_errors,
                                  const BvhReadOptions& options = {});

// Frames of resample(m, fps_out) (motion.h) for a motion m of `frames` frames at `fps_in`,
// without the motion. 0 for no frames; both rates > 0.
int64_t resampled_frame_count(int64_t frames, double fps_in, double fps_out);

}  // namespace sb::motion
