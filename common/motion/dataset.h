#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/motion/features.h"
#include "common/util/json.h"
#include "common/util/status.h"

// A site's training data: every .bvh file of a directory, resampled to one frame rate, encoded
// (features.h) and cut into overlapping fixed-length clips; plus the per-feature statistics
// that standardize them.
namespace sb::motion {

struct ClipOptions {
    double fps = 30;          // every file is resampled to this rate (slerp), frames per second
    int frames = 150;         // frames per clip
    int stride = 8;           // frames between the starts of consecutive clips
    FeatureOptions features;  // contact joints and thresholds (its fps is replaced by `fps`)
    BvhReadOptions bvh;       // unit, up axis, size limits
    // false: a file whose skeleton differs from the first good file's fails. true: it is read,
    // encoded and reported on its own skeleton, but its clips are left out of the dataset (for
    // looking at a folder of mixed rigs: site_trainer inspect --mixed).
    bool mixed_skeletons = false;
    // true: each file also yields the clips of its left-right mirror image (mirror.h), under the
    // file's own name, so a file and its image stay one privacy unit. Fails on a rig without
    // left/right joint pairs or one that is not symmetric.
    bool mirror = false;
    // Set: every file is encoded with this layout (a base model's) and must have a compatible
    // skeleton, and it is the dataset's layout; unset: the first good file's.
    std::optional<FeatureLayout> layout;
    Status validate() const;
};

// One training example: `frames` consecutive frames of one file.
struct Clip {
    std::string file;              // file name the clip comes from
    int start_frame = 0;           // first frame, at ClipOptions::fps
    bool mirrored = false;         // from the file's mirror image (ClipOptions::mirror)
    std::vector<float> features;   // [frames * F] float32, raw units
    std::vector<float> condition;  // [frames * C] float32, raw units
};

// What happened to one file.
struct FileReport {
    std::filesystem::path path;
    Status status;       // ok, or the exact error ("walk.bvh:212: ...")
    int frames_in = 0;   // frames in the file
    double fps_in = 0;   // the file's frame rate
    int joints = 0;      // joints after folding static roots
    int frames_out = 0;  // frames after resampling to ClipOptions::fps
    int clips = 0;       // clips it yields (its mirror image's included)
    BvhReadInfo read;    // the reader's unit, up axis and tolerated irregularities
    // e.g. "shorter than one clip (120 < 150 frames at 30 fps)"; the reader's notes first
    std::string note;
};

struct Dataset {
    FeatureLayout layout;  // from the first good file (in name order)
    std::vector<Clip> clips;
    std::vector<FileReport> files;  // every .bvh in name order
    int failed_files() const;
};

// A file read, resampled and encoded, for callers that want more than clips (inspect
// --reconstruct).
struct PreparedFile {
    Motion source;          // as read
    Motion resampled;       // at ClipOptions::fps
    EncodedMotion encoded;  // of `resampled`
    FeatureLayout layout;   // the features' layout (the dataset's)
};
using FileVisitor = std::function<void(const FileReport& report, const PreparedFile* prepared)>;

// Reads every *.bvh (any case) directly in `dir`, in name order. A broken file, or one whose
// skeleton differs from the first good file's (unless ClipOptions::mixed_skeletons), gets its
// error in its report and is skipped; the others are still read. `visit`, when set, sees every file
// (prepared is null for failures). Fails only when the directory cannot be read, holds no .bvh file
// or options are invalid.
Result<Dataset> scan_clips(const std::filesystem::path& dir, const ClipOptions& options = {},
                           const FileVisitor& visit = {});
// scan_clips, but any failed file (parse error, different skeleton) fails the whole call,
// naming the file and the cause; as does a directory that yields no clip.
Result<Dataset> load_clips(const std::filesystem::path& dir, const ClipOptions& options = {});

// One file, read + resampled + encoded. `layout` null: made from this file's skeleton;
// otherwise the file's skeleton must be compatible with it (describe_skeleton_difference).
Result<PreparedFile> prepare_file(const std::filesystem::path& path, const ClipOptions& options,
                                  const FeatureLayout* layout = nullptr);
// The same for a motion already read; `name` prefixes errors.
Result<PreparedFile> prepare_motion(Motion source, const std::string& name,
                                    const ClipOptions& options,
                                    const FeatureLayout* layout = nullptr);
// Clips of an encoded motion: starts 0, stride, 2 stride, ... while a whole clip fits.
std::vector<Clip> slice_clips(const EncodedMotion& encoded, const FeatureLayout& layout,
                              const ClipOptions& options, const std::string& file);

constexpr int kStandardizationVersion = 1;
constexpr double kDefaultMinStd = 1e-2;

// Per-channel mean and standard deviation of features and condition over all frames of all
// clips. Standard deviations are floored (min_std) so constant channels (a joint that never
// turns) do not blow up when standardized.
struct Standardization {
    int version = kStandardizationVersion;
    std::vector<float> feature_mean;    // [F]
    std::vector<float> feature_std;     // [F], >= min_std
    std::vector<float> condition_mean;  // [C]
    std::vector<float> condition_std;   // [C], >= min_std

    json::Value to_json() const;
    static Result<Standardization> from_json(const json::Value& value);
    bool operator==(const Standardization&) const = default;

    // In place: (x - mean) / std, and back. `values` is [T * F] (or [T * C]).
    void standardize_features(std::vector<float>& values) const;
    void unstandardize_features(std::vector<float>& values) const;
    void standardize_condition(std::vector<float>& values) const;
    void unstandardize_condition(std::vector<float>& values) const;
};

// InvalidArgument when there are no clips or their sizes disagree with the layout.
Result<Standardization> compute_standardization(const std::vector<Clip>& clips,
                                                const FeatureLayout& layout,
                                                double min_std = kDefaultMinStd);

}  // namespace sb::motion
