#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "common/net/identity.h"
#include "common/util/status.h"

// The allowlist (sites.json) and the operator's style assignments (styles.json).
//
// sites.json: {"format": "stylebridge-sites", "version": 1, "sites": [
//   {"name", "role": "site"|"client"|"worker", "curve_public", "ed25519_public", "fingerprint",
//    "added": time, "revoked": bool, "revoked_at": time or ""}]}
// Names are unique forever (a revoked name is not reused; give its styles to a new site with
// `coordinator styles assign`); a key belongs to at most one entry.
//
// styles.json: {"format": "stylebridge-styles", "version": 1, "assigned": {"<style>": "<site>"}}
// A style's owner is the site the operator assigned it to, else the site that published its first
// version; a style with neither may be claimed by any site by publishing it.
namespace sb::coord {

// A worker runs transfers the coordinator hands it (coordinator worker, common/net/mdp.h).
enum class Role { kSite, kClient, kWorker };
std::string_view role_name(Role role);
Result<Role> role_from_name(std::string_view name);

struct SiteEntry {
    std::string name;
    Role role = Role::kSite;
    net::PublicIdentity keys;
    std::string added;  // UTC time
    bool revoked = false;
    std::string revoked_at;  // UTC time, empty unless revoked
};

struct SiteList {
    std::vector<SiteEntry> sites;

    const SiteEntry* find_name(std::string_view name) const;
    const SiteEntry* find_curve(const std::string& curve_public_z85) const;
};

struct StyleAssignments {
    std::map<std::string, std::string> assigned;  // style -> site
};

Result<SiteList> read_site_list(const std::filesystem::path& path);
Status write_site_list(const std::filesystem::path& path, const SiteList& list);
Result<StyleAssignments> read_style_assignments(const std::filesystem::path& path);
Status write_style_assignments(const std::filesystem::path& path, const StyleAssignments& styles);

// Operator actions; each validates and rewrites the file atomically.
Result<SiteEntry> add_site(const std::filesystem::path& path, const std::string& name, Role role,
                           const net::PublicIdentity& keys);
Result<SiteEntry> revoke_site(const std::filesystem::path& path, const std::string& name);

// A file re-read when it changes (another process - `coordinator sites revoke` - rewrites it
// atomically, so a new inode or mtime means a new version). Thread-safe.
template <typename T>
class ReloadingFile {
public:
    using Reader = Result<T> (*)(const std::filesystem::path&);
    ReloadingFile(std::filesystem::path path, Reader reader)
        : path_(std::move(path)), reader_(reader) {}
    // The current content; on a read error the last good content is kept and the error returned.
    Result<T> get();

private:
    std::filesystem::path path_;
    Reader reader_;
    std::mutex mutex_;
    std::optional<T> value_;
    std::array<int64_t, 4> stamp_{};  // inode, size, mtime s, mtime ns
};

extern template class ReloadingFile<SiteList>;
extern template class ReloadingFile<StyleAssignments>;

}  // namespace sb::coord
