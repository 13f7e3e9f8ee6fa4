#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/motion/features.h"
#include "common/motion/motion_size.h"
#include "common/util/status.h"

// Read-only lookup of trained models in a coordinator store (the publishing side is
// coordinator/store/registry.h). Layout:
//   <store>/models/<style>/<version>/{manifest.json, weights.safetensors[, manifest.sig]}
// <style> is a name as util::is_valid_name says; <version> a positive decimal integer without
// leading zeros. Any other entry (".staging-*", "tmp", files) is not a model and is ignored:
// version directories only appear complete (atomic rename), so a reader never sees half a bundle.
namespace sb::coord {

struct StoredModel {
    std::string style;
    int64_t version = 0;        // >= 1
    std::filesystem::path dir;  // the model directory (load_model_dir reads it)
};

// The one scan of a models/ directory, for these lookups and for the registry (its listing and
// its next version number). A style is a subdirectory named by the name rule, a version a
// subdirectory of a style named by parse_version_name; every other entry is skipped.
//
// "1" -> 1; anything else ("0", leading zeros, signs, ".staging-3", more than 18 digits) ->
// nullopt.
std::optional<int64_t> parse_version_name(std::string_view name);
// The styles under `models_dir`, in name order. IoError when it cannot be listed.
Result<std::vector<std::string>> scan_styles(const std::filesystem::path& models_dir);
// The versions under `style_dir`, ascending. IoError when it cannot be listed.
Result<std::vector<int64_t>> scan_versions(const std::filesystem::path& style_dir);

// InvalidArgument unless `style` follows the name rule (common/util/names.h).
Status check_style_name(std::string_view style);

// Every model in the store: styles in name order, each style's versions ascending. An empty
// models/ gives an empty list; a store without models/ is NotFound.
Result<std::vector<StoredModel>> list_models(const std::filesystem::path& store);

// The model of `style` at `version`, or its latest version when `version` is 0. NotFound names
// what exists instead ("style 'jazz' not in store S (styles: angry, happy)", "version 3 of
// 'happy' not in store S (versions: 1, 2)").
Result<StoredModel> find_model(const std::filesystem::path& store, std::string_view style,
                               int64_t version = 0);

// The frame rate of a model's motions (its manifest's layout fps), read from
// `model_dir`/manifest.json without loading the model. A transfer resamples the motion sent to
// it, so it bounds the transfer's work before any model loads. NotFound / IoError for the file,
// InvalidArgument for a manifest that does not parse.
Result<double> model_frame_rate(const std::filesystem::path& model_dir);
// The clip length (frames) the model was trained on (its manifest's architecture.frames), read
// the same way: the window a transfer runs the model on, for estimating its cost.
Result<int64_t> model_clip_frames(const std::filesystem::path& model_dir);
// The model's feature layout (its manifest's `layout`: skeleton, frame rate, channels), read the
// same way: what a transfer's motion is checked against (motion::check_header_skeleton) before
// its frame lines are parsed or the weights load.
Result<motion::FeatureLayout> model_layout(const std::filesystem::path& model_dir);

// The header of the BVH file `motion` (read within the reader's bounds: motion::read_bvh_header),
// checked against the skeleton of `source`, the model the motion would be inverted with
// (motion::check_header_skeleton): for transfers from a store, before the frame lines are parsed
// or any weights load. The errors of both, the skeleton's prefixed with the file's name.
Result<motion::BvhHeader> read_transfer_header(const std::filesystem::path& motion,
                                               const StoredModel& source);

// The directory of the base an adapter names (model/manifest.h AdapterRecord): the version of
// style `base` under `models_dir` (a store's models/, or a worker's cache: <style>/<version>)
// whose manifest is a base with content digest `base_sha256` (model::base_digest). NotFound
// naming the base and digest when there is no such base.
Result<std::filesystem::path> find_base_dir(const std::filesystem::path& models_dir,
                                            std::string_view base, std::string_view base_sha256);
// The models directory a model directory (<models>/<style>/<version>) is in.
std::filesystem::path models_dir_of(const std::filesystem::path& model_dir);

}  // namespace sb::coord
