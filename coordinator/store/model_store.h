#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/status.h"

// Read-only lookup of trained models in a coordinator store (the publishing side is
// coordinator/registry.h). Layout:
//   <store>/models/<style>/<version>/{manifest.json, weights.safetensors[, manifest.sig]}
// <style> is a name as net::is_valid_name says; <version> a positive decimal integer without
// leading zeros. Any other entry (".staging-*", "tmp", files) is not a model and is ignored:
// version directories only appear complete (atomic rename), so a reader never sees half a bundle.
namespace sb::coord {

struct StoredModel {
    std::string style;
    int64_t version = 0;         // >= 1
    std::filesystem::path dir;   // the model directory (load_model_dir reads it)
};

// InvalidArgument unless `style` is 1..64 of [a-z0-9_-] starting with [a-z0-9].
Status check_style_name(std::string_view style);

// Every model in the store: styles in name order, each style's versions ascending. An empty
// models/ gives an empty list; a store without models/ is NotFound.
Result<std::vector<StoredModel>> list_models(const std::filesystem::path& store);

// The model of `style` at `version`, or its latest version when `version` is 0. NotFound names
// what exists instead ("style 'jazz' not in store S (styles: angry, happy)", "version 3 of
// 'happy' not in store S (versions: 1, 2)").
Result<StoredModel> find_model(const std::filesystem::path& store, std::string_view style,
                               int64_t version = 0);

}  // namespace sb::coord
