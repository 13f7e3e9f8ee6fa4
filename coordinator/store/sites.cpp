#include "coordinator/store/sites.h"

#include <sys/stat.h>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {

namespace {

constexpr std::string_view kSitesFormat = "stylebridge-sites";
constexpr std::string_view kStylesFormat = "stylebridge-styles";
constexpr uint64_t kMaxListBytes = 16u << 20;

Result<json::Object> read_object(const std::filesystem::path& path, std::string_view format) {
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, kMaxListBytes));
    Result<json::Value> value = json::parse(text);
    if (!value.ok()) return value.status().with_prefix(path.string());
    if (!value->is_object()) return Status::corrupt(path.string() + ": must be a JSON object");
    json::Object object = std::move(value->as_object());
    Result<std::string> got = json::get_string(object, "format", 64);
    if (!got.ok() || *got != format) {
        return Status::corrupt(path.string() + ": not a " + std::string(format) + " file");
    }
    Result<int64_t> version = json::get_int(object, "version", 0, 1 << 20);
    if (!version.ok() || *version != kStoreFormatVersion) {
        return Status::corrupt(path.string() + ": unsupported version (this build reads 1)");
    }
    return object;
}

}  // namespace

std::string_view role_name(Role role) {
    switch (role) {
        case Role::kSite:
            return "site";
        case Role::kClient:
            return "client";
        case Role::kWorker:
            return "worker";
    }
    return "site";
}

Result<Role> role_from_name(std::string_view name) {
    if (name == "site") return Role::kSite;
    if (name == "client") return Role::kClient;
    if (name == "worker") return Role::kWorker;
    return Status::invalid_argument("role must be 'site', 'client' or 'worker', got " +
                                    net::quote_untrusted(name));
}

const SiteEntry* SiteList::find_name(std::string_view name) const {
    for (const SiteEntry& s : sites) {
        if (s.name == name) return &s;
    }
    return nullptr;
}

const SiteEntry* SiteList::find_curve(const std::string& curve_public_z85) const {
    for (const SiteEntry& s : sites) {
        if (s.keys.curve_public == curve_public_z85) return &s;
    }
    return nullptr;
}

Result<SiteList> read_site_list(const std::filesystem::path& path) {
    SB_ASSIGN_OR_RETURN(json::Object object, read_object(path, kSitesFormat));
    SB_RETURN_IF_ERROR(json::only_keys(object, {"format", "version", "sites"}, path.string()));
    SB_ASSIGN_OR_RETURN(const json::Array* entries, json::get_array(object, "sites", 1 << 16));
    SiteList list;
    for (size_t i = 0; i < entries->size(); ++i) {
        auto where = path.string() + ": sites[" + std::to_string(i) + "]";
        const json::Value& item = (*entries)[i];
        if (!item.is_object()) return Status::corrupt(where + ": must be an object");
        const json::Object& e = item.as_object();
        auto fail = [&](const Status& s) { return Status::corrupt(where + ": " + s.message()); };
        Status keys = json::only_keys(e,
                                      {"name", "role", "curve_public", "ed25519_public",
                                       "fingerprint", "added", "revoked", "revoked_at"},
                                      "entry");
        if (!keys.ok()) return fail(keys);
        SiteEntry entry;
        Result<std::string> name = json::get_string(e, "name", net::kMaxNameLength);
        if (!name.ok()) return fail(name.status());
        entry.name = *name;
        Result<std::string> role = json::get_string(e, "role", 16);
        if (!role.ok()) return fail(role.status());
        Result<Role> parsed_role = role_from_name(*role);
        if (!parsed_role.ok()) return fail(parsed_role.status());
        entry.role = *parsed_role;
        // The key fields have exactly the public key file's shape: reuse its strict reader.
        json::Object key_object;
        key_object["format"] = "stylebridge-public-key";
        key_object["version"] = net::kIdentityFormatVersion;
        for (const char* k : {"curve_public", "ed25519_public"}) {
            auto it = e.find(k);
            if (it == e.end()) return fail(Status::invalid_argument(std::string("missing ") + k));
            key_object[k] = it->second;
        }
        Result<net::PublicIdentity> identity = net::parse_public_identity(json::dump(key_object));
        if (!identity.ok()) return fail(identity.status());
        entry.keys = *identity;
        Result<std::string> added = json::get_string(e, "added", 32);
        Result<bool> revoked = json::get_bool(e, "revoked");
        Result<std::string> revoked_at = json::get_string(e, "revoked_at", 32);
        if (!added.ok()) return fail(added.status());
        if (!revoked.ok()) return fail(revoked.status());
        if (!revoked_at.ok()) return fail(revoked_at.status());
        entry.added = *added;
        entry.revoked = *revoked;
        entry.revoked_at = *revoked_at;
        if (list.find_name(entry.name) != nullptr) {
            return Status::corrupt(where + ": duplicate name '" + entry.name + "'");
        }
        if (list.find_curve(entry.keys.curve_public) != nullptr) {
            return Status::corrupt(where + ": key already listed under another name");
        }
        list.sites.push_back(std::move(entry));
    }
    return list;
}

Status write_site_list(const std::filesystem::path& path, const SiteList& list) {
    json::Array entries;
    for (const SiteEntry& s : list.sites) {
        json::Object e;
        e["name"] = s.name;
        e["role"] = std::string(role_name(s.role));
        e["curve_public"] = s.keys.curve_public;
        e["ed25519_public"] = util::to_hex(s.keys.signing_key);
        e["fingerprint"] = net::fingerprint(s.keys);
        e["added"] = s.added;
        e["revoked"] = s.revoked;
        e["revoked_at"] = s.revoked_at;
        entries.push_back(std::move(e));
    }
    json::Object o;
    o["format"] = std::string(kSitesFormat);
    o["version"] = kStoreFormatVersion;
    o["sites"] = std::move(entries);
    return util::write_file_atomic(path, json::dump_pretty(o));
}

Result<StyleAssignments> read_style_assignments(const std::filesystem::path& path) {
    SB_ASSIGN_OR_RETURN(json::Object object, read_object(path, kStylesFormat));
    SB_RETURN_IF_ERROR(json::only_keys(object, {"format", "version", "assigned"}, path.string()));
    SB_ASSIGN_OR_RETURN(const json::Object* assigned, json::get_object(object, "assigned"));
    StyleAssignments styles;
    for (const auto& [style, site] : *assigned) {
        if (!net::is_valid_name(style) || !site.is_string() ||
            !net::is_valid_name(site.as_string())) {
            return Status::corrupt(path.string() + ": bad assignment for style " +
                                   net::quote_untrusted(style));
        }
        styles.assigned[style] = site.as_string();
    }
    return styles;
}

Status write_style_assignments(const std::filesystem::path& path, const StyleAssignments& styles) {
    json::Object assigned;
    for (const auto& [style, site] : styles.assigned) assigned[style] = site;
    json::Object o;
    o["format"] = std::string(kStylesFormat);
    o["version"] = kStoreFormatVersion;
    o["assigned"] = std::move(assigned);
    return util::write_file_atomic(path, json::dump_pretty(o));
}

Result<SiteEntry> add_site(const std::filesystem::path& path, const std::string& name, Role role,
                           const net::PublicIdentity& keys) {
    SB_RETURN_IF_ERROR(util::check_name(name, "site name"));
    SB_ASSIGN_OR_RETURN(FileLock lock, FileLock::acquire(path));  // against concurrent commands
    SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(path));
    if (const SiteEntry* existing = list.find_name(name)) {
        return Status::already_exists(
            "a " + std::string(role_name(existing->role)) + " named '" + name + "' is already " +
            (existing->revoked ? "registered and was revoked; names are not reused: pick another "
                                 "name (and `coordinator styles assign` its styles to it)"
                               : "registered (revoke it first to replace its key)"));
    }
    if (const SiteEntry* existing = list.find_curve(keys.curve_public)) {
        return Status::already_exists("this key is already registered as '" + existing->name + "'" +
                                      (existing->revoked ? " (revoked)" : ""));
    }
    SiteEntry entry;
    entry.name = name;
    entry.role = role;
    entry.keys = keys;
    entry.added = audit::utc_now();
    list.sites.push_back(entry);
    SB_RETURN_IF_ERROR(write_site_list(path, list));
    return entry;
}

Result<SiteEntry> revoke_site(const std::filesystem::path& path, const std::string& name) {
    SB_ASSIGN_OR_RETURN(FileLock lock, FileLock::acquire(path));  // against concurrent commands
    SB_ASSIGN_OR_RETURN(SiteList list, read_site_list(path));
    for (SiteEntry& s : list.sites) {
        if (s.name != name) continue;
        if (s.revoked) {
            return Status::already_exists("'" + name + "' was already revoked at " + s.revoked_at);
        }
        s.revoked = true;
        s.revoked_at = audit::utc_now();
        SB_RETURN_IF_ERROR(write_site_list(path, list));
        return s;
    }
    return Status::not_found("no site or client named " + net::quote_untrusted(name) +
                             " (see `coordinator sites list`)");
}

template <typename T>
Result<T> ReloadingFile<T>::get() {
    std::lock_guard guard(mutex_);
    struct stat info {};
    if (::stat(path_.c_str(), &info) != 0) {
        if (value_) return *value_;
        return Status::not_found(path_.string() + ": missing");
    }
    std::array<int64_t, 4> stamp = {
        static_cast<int64_t>(info.st_ino), static_cast<int64_t>(info.st_size),
        static_cast<int64_t>(info.st_mtim.tv_sec), static_cast<int64_t>(info.st_mtim.tv_nsec)};
    if (value_ && stamp == stamp_) return *value_;
    Result<T> fresh = reader_(path_);
    if (!fresh.ok()) return fresh.status();
    value_ = *fresh;
    stamp_ = stamp;
    return *value_;
}

template class ReloadingFile<SiteList>;
template class ReloadingFile<StyleAssignments>;
template class ReloadingFile<Withdrawals>;

}  // namespace sb::coord
