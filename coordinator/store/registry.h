#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/net/protocol.h"
#include "common/util/status.h"
#include "coordinator/store/model_store.h"

// The publishing side of the model registry, store/models/<style>/<version>/ (the read side used
// by transfers, and the one scan of models/ both use, is coordinator/store/model_store.h).
//
// A version directory holds manifest.json, manifest.sig, weights.safetensors and entry.json (what
// the coordinator checked: site, digests, time). It only ever appears complete: the bundle is
// staged elsewhere on the same filesystem, every file and the directory are fsynced, then one
// rename() makes it visible and the parent is fsynced. A crash at any moment leaves the old
// registry or the new one. Versions of a style are 1, 2, 3, ... in publication order. Entries of
// models/ and models/<style>/ that are not such names (".staging-*", editor files) are ignored.
namespace sb::coord {

constexpr int kRegistryEntryVersion = 1;

struct RegistryEntry {
    std::string style;
    int64_t version = 0;
    std::string site;  // the publishing site (ZAP identity = signed manifest field)
    std::string manifest_sha256;
    std::string weights_sha256;
    int64_t weights_bytes = 0;
    int64_t published_at = 0;  // ms since the epoch, from the signed manifest
    std::string accepted_at;   // UTC time of the commit
    std::string upload;        // upload id it came from
    // "style" (a model of its own), "base" or "adapter" (model/manifest.h ModelKind).
    std::string kind = "style";
    // A base: its own content digest (model::base_digest), which its adapters name. An adapter:
    // its base's name and content digest. Empty for a style model.
    std::string base;
    std::string base_sha256;

    net::ModelInfo info() const;
};

class Registry {
public:
    explicit Registry(std::filesystem::path models_dir) : models_dir_(std::move(models_dir)) {}

    // Every published version, by style then version. A version directory without a valid
    // entry.json is reported as corrupt (it cannot be produced by publish()).
    Result<std::vector<RegistryEntry>> scan() const;

    // Makes the bundle in `bundle_dir` (manifest.json, manifest.sig, weights.safetensors) version
    // entry.version of entry.style, or latest+1 when entry.version is 0 (filling it); a version
    // not after the latest stored one is refused. `bundle_dir` must be on the same filesystem
    // (the store's uploads/); it is consumed. Not safe to call concurrently for one store (the
    // server calls it from a single thread).
    Result<RegistryEntry> publish(RegistryEntry entry, const std::filesystem::path& bundle_dir);

    std::filesystem::path version_dir(const std::string& style, int64_t version) const;
    const std::filesystem::path& models_dir() const { return models_dir_; }

private:
    std::filesystem::path models_dir_;
};

std::string entry_to_json(const RegistryEntry& entry);
Result<RegistryEntry> entry_from_json(std::string_view text);

// The base `adapter` was trained on, among `entries`: kind base, named adapter.base, with the
// content digest adapter.base_sha256 (a base republished with other weights is another base).
// Null when `adapter` is not an adapter or its base is not among them.
const RegistryEntry* find_base_entry(const std::vector<RegistryEntry>& entries,
                                     const RegistryEntry& adapter);

}  // namespace sb::coord
