#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/motion/motion.h"
#include "common/util/json.h"
#include "common/util/status.h"

// The motion page of `render html`: one self-contained HTML file (three.js and the motions
// inside it, nothing fetched) that plays several motions in lock-step. The page's script is
// examples/viewer/src/motion_page.js; this side measures the motions and embeds them.
//
// Embedded data (<script type="application/json" id="sb-data">), frame-major everywhere:
//   {"format": 1, "fps": page frame rate, "motions": [{
//      "label", "file" (the BVH path given), "frames" T, "source_fps", "source_frames",
//      "joints": [J names], "parents": [J, -1 for the root],
//      "root": base64 of float32 little-endian [T * 3], the root's world position, metres, Y up,
//      "body": base64 of int16 little-endian [T * (J-1) * 3], joints 1.. minus the root, in
//              units of "body_scale" metres (the largest offset / 32767: well under 0.1 mm),
//      "contacts": [{"joint", "side": "left"|"right"|"", "runs": [[begin, end), ...]}],
//                  foot contact by the features' rule (common/motion/features.h),
//      "acceleration": [T] mean joint acceleration magnitude, m/s^2 (null at the first and
//                      last frame, where it has no second difference),
//      "keyframes": [frames] pinned by a transfer (absent when none was given),
//      "keyframes_from": the `coordinator transfer --json` file they came from}]}
namespace sb::viewer {

struct PageMotion {
    std::string label;      // shown beside the figure and its lane
    std::string file;       // the BVH path (for the page's tooltip)
    motion::Motion motion;  // at the page's frame rate
    double source_fps = 0;  // of the file, before resampling
    int source_frames = 0;
    std::optional<std::vector<int>> keyframes;  // frames of `motion` a transfer pinned
    std::string keyframes_from;                 // where they came from
};

struct MotionPageOptions {
    std::string title = "StyleBridge: motions";  // the page's title and heading
    std::string subtitle;                        // a line under the heading (may be empty)
};

// The embedded data above. InvalidArgument when there is no motion, the motions' frame rates
// differ, or a keyframe lies outside its motion.
Result<json::Value> motion_page_data(const std::vector<PageMotion>& motions);

// The whole page. Unavailable when this build has no page script (three.js was not
// installed when it was built: run .ci/install, then .ci/build).
Result<std::string> motion_page_html(const std::vector<PageMotion>& motions,
                                     const MotionPageOptions& options);

// True when this build embeds the motion page's script (three.js from the npm registry).
bool motion_page_available();

// The keyframes a transfer reports: `coordinator transfer --json` output (one object, the last
// line of the file when there are several).
struct TransferKeyframes {
    std::string output;       // the BVH file the transfer wrote
    std::vector<int> frames;  // "keyframe_frames": frames of the output it pinned
    double fps = 0;           // "fps_out": their frame rate
};
Result<TransferKeyframes> read_transfer_keyframes(const std::filesystem::path& path);

// `frames` (at `from_fps`) at `to_fps`, rounded to the nearest frame and kept inside [0, count).
std::vector<int> rescale_frames(const std::vector<int>& frames, double from_fps, double to_fps,
                                int count);

}  // namespace sb::viewer
