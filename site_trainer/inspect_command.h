#pragma once

#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/motion/motion.h"
#include "common/util/status.h"

// `site_trainer inspect` as a library call: run_inspect reads every .bvh file of a directory as
// training would (and writes reconstructions when asked), print() renders the report as the
// command does (text table or JSON; the JSON fields are listed in inspect_command.cpp).
namespace sb::site {

struct InspectOptions {
    std::string data_dir;         // directory of .bvh files
    std::string reconstruct_dir;  // empty: nothing is written
    double fps = 30;              // resampling rate of the features, frames per second
    int frames = 150;             // frames per clip
    int stride = 8;               // frames between clip starts
    std::string unit = "auto";    // length unit of the files (motion::parse_length_unit)
    std::string up = "auto";      // up axis of the files (motion::parse_up_axis)
    bool mixed = false;           // files may have different skeletons (each on its own)

    Status validate() const {
        if (data_dir.empty()) return Status::invalid_argument("--data DIR is required");
        auto length_unit = motion::parse_length_unit(unit);
        if (!length_unit.ok()) return length_unit.status().with_prefix("--unit");
        auto up_axis = motion::parse_up_axis(up);
        if (!up_axis.ok()) return up_axis.status().with_prefix("--up");
        motion::ClipOptions options = clip_options();
        return options.validate();
    }
    // Call after validate().
    motion::ClipOptions clip_options() const {
        motion::ClipOptions options;
        options.fps = fps;
        options.frames = frames;
        options.stride = stride;
        if (auto u = motion::parse_length_unit(unit); u.ok()) options.bvh.unit = *u;
        if (auto a = motion::parse_up_axis(up); a.ok()) options.bvh.up = *a;
        options.mixed_skeletons = mixed;
        return options;
    }
};

// What inspect found in one file.
struct FileRow {
    motion::FileReport report;
    std::optional<double> height_m;            // first frame: highest minus lowest joint, metres
    std::vector<std::string> contact_joints;   // the file's layout's contact joints
    std::vector<double> contact_fraction;      // per contact joint: frames flagged on the ground
    std::optional<motion::MotionError> error;  // written reconstruction vs the resampled original
    std::filesystem::path output;              // reconstruction written here
};

struct InspectReport {
    InspectOptions options;
    std::vector<FileRow> rows;                    // every .bvh file, in name order
    std::optional<motion::FeatureLayout> layout;  // the dataset's, when a file was good
    int clips = 0;                                // the dataset's clips
    int good = 0;                                 // files that were read and encoded
    int failed = 0;

    // Ok when no file failed; else InvalidArgument naming the count and the first failed file.
    Status verdict() const;
};

// Errors: the usage errors of options.validate(), a --reconstruct directory that is the data
// directory, an unreadable data directory. A file that fails is a row of the report.
Result<InspectReport> run_inspect(const InspectOptions& options);
void print(const InspectReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::site
