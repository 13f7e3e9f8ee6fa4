#pragma once

#include <string>
#include <vector>

#include "common/motion/motion.h"
#include "common/util/status.h"
#include "examples/render/canvas.h"

// Pictures of motions: stick-figure strips (one row per motion, poses at the same frames side by
// side, keyframes marked, like Figure 7 of the KMCG paper) and a top view of root paths.
namespace sb::render {

struct LabeledMotion {
    std::string label;             // row or legend label
    const motion::Motion* motion;  // not owned; all rows are expected at the same fps
};

struct StripOptions {
    std::vector<int> frames;        // frames to draw in every row; empty: `count` evenly spaced
    int count = 8;                  // poses per row when `frames` is empty
    std::vector<int> keyframes;     // frames marked as keyframes (a highlighted panel)
    double pixels_per_metre = 110;  // figure scale
    std::string title;              // optional line above the strip

    Status validate() const;
};

// Side view (orthographic, looking at each row's figure from its right, so it walks to the
// right), each pose centred in its panel. Frames past a row's end leave its panel empty.
// InvalidArgument when there are no motions or no requested frame exists in any of them.
Result<Canvas> render_strip(const std::vector<LabeledMotion>& motions, const StripOptions& options);

struct PathOptions {
    int size = 800;              // the picture is size x size pixels
    std::vector<int> keyframes;  // frames marked with a dot on every path
    std::string title;           // optional line above the plot

    Status validate() const;
};

// Top view of every motion's root path (x to the right, z down the page, 1 m grid), start and
// end marked, with a legend. InvalidArgument when there are no motions.
Result<Canvas> render_paths(const std::vector<LabeledMotion>& motions, const PathOptions& options);

// Frames drawn by render_strip for a motion of `frames` frames: `count` evenly spaced from the
// first to the last frame.
std::vector<int> evenly_spaced_frames(int frames, int count);

}  // namespace sb::render
