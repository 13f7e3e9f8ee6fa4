#include "coordinator/server/registry_index.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <set>

#include "coordinator/store/model_store.h"

namespace sb::coord {

RegistryIndex::RegistryIndex(const StorePaths& store, const Registry& registry,
                             ReloadingFile<SiteList>& sites)
    : registry_(registry),
      sites_(sites),
      styles_(store.styles(), &read_style_assignments),
      withdrawals_(withdrawals_path(store), &read_withdrawals) {}

Status RegistryIndex::load(const std::vector<audit::Record>& log, AuditRecorder& audit) {
    SB_ASSIGN_OR_RETURN(std::vector<RegistryEntry> scanned, registry_.scan());
    std::set<std::pair<std::string, int64_t>> recorded;
    for (const audit::Record& r : log) {
        if ((r.entry.kind != "publish-commit" && r.entry.kind != "registry-recovered") ||
            r.entry.decision != "accepted") {
            continue;
        }
        const json::Value* style = r.entry.detail.find("style") != r.entry.detail.end()
                                       ? &r.entry.detail.at("style")
                                       : nullptr;
        auto version_it = r.entry.detail.find("version");
        if (style && style->is_string() && version_it != r.entry.detail.end() &&
            version_it->second.is_int()) {
            recorded.insert({style->as_string(), version_it->second.as_int()});
        }
    }
    std::lock_guard guard(mutex_);
    entries_ = std::move(scanned);
    for (const auto& [style, version] : recorded) {
        int64_t& last = last_version_[style];
        last = std::max(last, version);
    }
    for (const RegistryEntry& e : entries_) {
        int64_t& last = last_version_[e.style];
        last = std::max(last, e.version);
        if (recorded.count({e.style, e.version}) != 0) continue;
        json::Object detail;
        detail["style"] = e.style;
        detail["version"] = e.version;
        detail["site"] = e.site;
        detail["manifest_sha256"] = e.manifest_sha256;
        detail["weights_sha256"] = e.weights_sha256;
        SB_ASSIGN_OR_RETURN(audit::Receipt receipt,
                            audit.record("coordinator", "registry-recovered", 0, "", "accepted",
                                         "model in the registry without a commit record (a crash "
                                         "between storing it and recording it)",
                                         detail));
        spdlog::warn("audit: recorded {}/{} found without a commit record (record {})", e.style,
                     e.version, receipt.seq);
    }
    return {};
}

std::string RegistryIndex::withdrawn_reason(const RegistryEntry& entry) {
    Result<Withdrawals> withdrawn = withdrawals_.get();
    if (!withdrawn.ok() && withdrawn.status().code() != StatusCode::kNotFound) {
        return "the coordinator's withdrawal list is unreadable";
    }
    const Withdrawal* w = withdrawn.ok() ? withdrawn->find(entry.style, entry.version) : nullptr;
    if (w != nullptr) return "withdrawn by the operator at " + w->time + ": " + w->reason;
    Result<SiteList> list = sites_.get();
    if (!list.ok()) return "the coordinator's allowlist is unreadable";
    const SiteEntry* site = list->find_name(entry.site);
    if (site == nullptr || site->revoked) {
        return "withdrawn: its site '" + entry.site + "' was revoked" +
               (site != nullptr ? " at " + site->revoked_at : std::string());
    }
    return "";
}

std::vector<RegistryEntry> RegistryIndex::available() {
    std::vector<RegistryEntry> all;
    {
        std::lock_guard guard(mutex_);
        all = entries_;
    }
    std::vector<RegistryEntry> out;
    for (RegistryEntry& e : all) {
        if (withdrawn_reason(e).empty()) out.push_back(std::move(e));
    }
    return out;
}

std::optional<RegistryEntry> RegistryIndex::find(const std::string& style, int64_t version) {
    if (version != 0) {
        std::lock_guard guard(mutex_);
        for (const RegistryEntry& e : entries_) {
            if (e.style == style && e.version == version) return e;
        }
        return std::nullopt;
    }
    std::optional<RegistryEntry> best;
    for (const RegistryEntry& e : available()) {
        if (e.style == style && (!best || e.version > best->version)) best = e;
    }
    return best;
}

Result<std::vector<RegistryEntry>> RegistryIndex::transfer_bases(const RegistryEntry& from,
                                                                 const RegistryEntry& to) {
    std::vector<RegistryEntry> bases;
    const std::vector<RegistryEntry> all = available();
    for (const RegistryEntry* entry : {&from, &to}) {
        const std::string name = entry->style + "/" + std::to_string(entry->version);
        if (entry->kind == "base") {
            return Status::invalid_argument(
                "model " + name +
                " is a base model, not a style: transfer between its adapters' styles");
        }
        if (entry->kind != "adapter") continue;
        const RegistryEntry* base = find_base_entry(all, *entry);
        if (base == nullptr) {
            return Status::not_found("the base '" + entry->base + "' (digest " +
                                     entry->base_sha256.substr(0, 16) + ") of adapter " + name +
                                     " is not in the registry or is withdrawn");
        }
        const bool known = std::any_of(bases.begin(), bases.end(), [&](const RegistryEntry& b) {
            return b.style == base->style && b.version == base->version;
        });
        if (!known) bases.push_back(*base);
    }
    return bases;
}

double RegistryIndex::model_fps(const RegistryEntry& entry) {
    const auto key = std::make_pair(entry.style, entry.version);
    auto known = fps_by_version_.find(key);
    if (known != fps_by_version_.end()) return known->second;
    Result<double> fps = model_frame_rate(registry_.version_dir(entry.style, entry.version));
    if (!fps.ok()) {
        spdlog::warn("{}", fps.status().message());
        return 0.0;
    }
    fps_by_version_.emplace(key, *fps);
    return *fps;
}

int64_t RegistryIndex::model_clip_frames(const RegistryEntry& entry) {
    const auto key = std::make_pair(entry.style, entry.version);
    auto known = clip_by_version_.find(key);
    if (known != clip_by_version_.end()) return known->second;
    Result<int64_t> frames =
        coord::model_clip_frames(registry_.version_dir(entry.style, entry.version));
    if (!frames.ok()) {
        spdlog::warn("{}", frames.status().message());
        return 0;
    }
    clip_by_version_.emplace(key, *frames);
    return *frames;
}

std::optional<std::string> RegistryIndex::assigned_owner(const std::string& style) {
    Result<StyleAssignments> assigned = styles_.get();
    if (!assigned.ok()) return std::nullopt;
    auto it = assigned->assigned.find(style);
    if (it == assigned->assigned.end()) return std::nullopt;
    return it->second;
}

Status RegistryIndex::check_owner(const std::string& style, const std::string& peer) {
    std::optional<std::string> assigned = assigned_owner(style);
    std::optional<std::pair<std::string, std::string>> owner;
    {
        std::lock_guard guard(mutex_);
        owner = style_owner(style, entries_, assigned);
    }
    if (owner && owner->first != peer) {
        return Status::permission_denied("style '" + style + "' belongs to site '" + owner->first +
                                         "' (" + owner->second +
                                         "); a site may only publish its own styles");
    }
    return {};
}

PublicationContext RegistryIndex::publication_context(const std::string& style,
                                                      std::vector<RegistryEntry>& registry) {
    PublicationContext context;
    context.assigned_owner = assigned_owner(style);
    {
        std::lock_guard guard(mutex_);
        registry = entries_;
        auto last = last_version_.find(style);
        if (last != last_version_.end()) context.last_version = last->second;
    }
    context.registry = &registry;
    return context;
}

void RegistryIndex::reserve_version(const std::string& style, int64_t version) {
    std::lock_guard guard(mutex_);
    int64_t& last = last_version_[style];
    last = std::max(last, version);
}

void RegistryIndex::add(const RegistryEntry& entry) {
    std::lock_guard guard(mutex_);
    entries_.push_back(entry);
}

SiteUsage RegistryIndex::site_usage(const std::string& site) {
    std::lock_guard guard(mutex_);
    SiteUsage usage;
    for (const RegistryEntry& e : entries_) {
        if (e.site != site) continue;
        ++usage.versions;
        usage.weights_bytes += static_cast<uint64_t>(std::max<int64_t>(0, e.weights_bytes));
    }
    return usage;
}

}  // namespace sb::coord
