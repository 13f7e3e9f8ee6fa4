#include "coordinator/store/registry.h"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "coordinator/store/model_store.h"

namespace sb::coord {

namespace {

constexpr std::string_view kEntryFormat = "stylebridge-registry-entry";
constexpr const char* kBundleFiles[] = {"manifest.json", "manifest.sig", "weights.safetensors"};

}  // namespace

net::ModelInfo RegistryEntry::info() const {
    return net::ModelInfo{style,          version,       site,         manifest_sha256,
                          weights_sha256, weights_bytes, published_at, kind,
                          base,           base_sha256};
}

std::string entry_to_json(const RegistryEntry& e) {
    json::Object o;
    o["format"] = std::string(kEntryFormat);
    o["v"] = kRegistryEntryVersion;
    o["style"] = e.style;
    o["version"] = e.version;
    o["site"] = e.site;
    o["manifest_sha256"] = e.manifest_sha256;
    o["weights_sha256"] = e.weights_sha256;
    o["weights_bytes"] = e.weights_bytes;
    o["published_at"] = e.published_at;
    o["accepted_at"] = e.accepted_at;
    o["upload"] = e.upload;
    // Only for bases and adapters, so the entries of style models read and write as before.
    if (e.kind != "style") {
        o["kind"] = e.kind;
        o["base_sha256"] = e.base_sha256;
        if (!e.base.empty()) o["base"] = e.base;
    }
    return json::dump_pretty(o);
}

Result<RegistryEntry> entry_from_json(std::string_view text) {
    SB_ASSIGN_OR_RETURN(json::Value value, json::parse(text));
    if (!value.is_object()) return Status::corrupt("entry.json must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o,
        {"format", "v", "style", "version", "site", "manifest_sha256", "weights_sha256",
         "weights_bytes", "published_at", "accepted_at", "upload", "kind", "base", "base_sha256"},
        "entry.json"));
    SB_ASSIGN_OR_RETURN(std::string format, json::get_string(o, "format", 64));
    if (format != kEntryFormat) return Status::corrupt("entry.json: wrong format");
    SB_ASSIGN_OR_RETURN(int64_t v, json::get_int(o, "v", 1, 1 << 20));
    if (v != kRegistryEntryVersion) return Status::corrupt("entry.json: unsupported version");
    RegistryEntry e;
    SB_ASSIGN_OR_RETURN(e.style, json::get_string(o, "style", net::kMaxNameLength));
    SB_ASSIGN_OR_RETURN(e.version, json::get_int(o, "version", 1, INT64_MAX));
    SB_ASSIGN_OR_RETURN(e.site, json::get_string(o, "site", net::kMaxNameLength));
    SB_ASSIGN_OR_RETURN(e.manifest_sha256, json::get_string(o, "manifest_sha256", 64));
    SB_ASSIGN_OR_RETURN(e.weights_sha256, json::get_string(o, "weights_sha256", 64));
    SB_ASSIGN_OR_RETURN(e.weights_bytes, json::get_int(o, "weights_bytes", 0, INT64_MAX));
    SB_ASSIGN_OR_RETURN(e.published_at, json::get_int(o, "published_at", 0, INT64_MAX));
    SB_ASSIGN_OR_RETURN(e.accepted_at, json::get_string(o, "accepted_at", 32));
    SB_ASSIGN_OR_RETURN(e.upload, json::get_string(o, "upload", 64));
    if (o.count("kind")) {
        SB_ASSIGN_OR_RETURN(e.kind, json::get_string(o, "kind", 16));
        if (e.kind != "base" && e.kind != "adapter") {
            return Status::corrupt("entry.json: kind must be base or adapter");
        }
        SB_ASSIGN_OR_RETURN(e.base_sha256, json::get_string(o, "base_sha256", 64));
        if (e.kind == "adapter") {
            SB_ASSIGN_OR_RETURN(e.base, json::get_string(o, "base", net::kMaxNameLength));
        }
    }
    return e;
}

std::filesystem::path Registry::version_dir(const std::string& style, int64_t version) const {
    return models_dir_ / style / std::to_string(version);
}

Result<std::vector<RegistryEntry>> Registry::scan() const {
    std::error_code ec;
    if (!std::filesystem::is_directory(models_dir_, ec)) {
        return Status::not_found(models_dir_.string() + ": no registry directory");
    }
    std::vector<RegistryEntry> entries;
    SB_ASSIGN_OR_RETURN(std::vector<std::string> styles, scan_styles(models_dir_));
    for (const std::string& style : styles) {
        SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, scan_versions(models_dir_ / style));
        for (int64_t version : versions) {
            const auto entry_path = version_dir(style, version) / "entry.json";
            Result<std::string> text = util::read_file(entry_path, 1 << 16);
            if (!text.ok()) {
                return Status::corrupt(entry_path.string() + ": " + text.status().message() +
                                       " (a version directory not made by the coordinator?)");
            }
            Result<RegistryEntry> entry = entry_from_json(*text);
            if (!entry.ok()) return entry.status().with_prefix(entry_path.string());
            if (entry->style != style || entry->version != version) {
                return Status::corrupt(entry_path.string() + ": says " + entry->style + "/" +
                                       std::to_string(entry->version) + " (moved by hand?)");
            }
            entries.push_back(std::move(*entry));
        }
    }
    return entries;  // by style, then version: the scan's order
}

Result<RegistryEntry> Registry::publish(RegistryEntry entry,
                                        const std::filesystem::path& bundle_dir) {
    SB_RETURN_IF_ERROR(util::check_name(entry.style, "style"));
    std::filesystem::path style_dir = models_dir_ / entry.style;
    if (!std::filesystem::exists(style_dir)) {
        SB_RETURN_IF_ERROR(util::ensure_directory(style_dir));
        SB_RETURN_IF_ERROR(util::fsync_directory(models_dir_));
    }
    SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, scan_versions(style_dir));
    const int64_t latest = versions.empty() ? 0 : versions.back();
    if (entry.version == 0) entry.version = latest + 1;
    if (entry.version <= latest) {
        return Status::already_exists(
            style_dir.string() + ": version " + std::to_string(entry.version) +
            " is not after the latest stored version " + std::to_string(latest) +
            " (version numbers are never reused)");
    }

    for (const char* name : kBundleFiles) SB_RETURN_IF_ERROR(util::fsync_file(bundle_dir / name));
    SB_RETURN_IF_ERROR(util::write_file_atomic(bundle_dir / "entry.json", entry_to_json(entry)));
    SB_RETURN_IF_ERROR(util::fsync_directory(bundle_dir));

    std::filesystem::path target = version_dir(entry.style, entry.version);
    // rename(2) of a directory onto a missing path is atomic; onto an existing one it fails.
    if (std::rename(bundle_dir.c_str(), target.c_str()) != 0) {
        return Status::io_error("cannot move the bundle to " + target.string() + ": " +
                                std::strerror(errno));
    }
    SB_RETURN_IF_ERROR(util::fsync_directory(style_dir));
    SB_RETURN_IF_ERROR(util::fsync_directory(bundle_dir.parent_path()));
    return entry;
}

const RegistryEntry* find_base_entry(const std::vector<RegistryEntry>& entries,
                                     const RegistryEntry& adapter) {
    if (adapter.kind != "adapter") return nullptr;
    const RegistryEntry* found = nullptr;
    for (const RegistryEntry& entry : entries) {
        if (entry.kind != "base" || entry.style != adapter.base ||
            entry.base_sha256 != adapter.base_sha256) {
            continue;
        }
        // The same content republished: the newest version serves.
        if (found == nullptr || entry.version > found->version) found = &entry;
    }
    return found;
}

}  // namespace sb::coord
