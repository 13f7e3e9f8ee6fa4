#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/util/status.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/limits.h"
#include "coordinator/store/publication.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"

// The server's view of the model registry: every version accepted so far (scanned at start,
// extended by each commit), the highest version number of each style ever recorded, and which
// versions may be listed and transferred now (not withdrawn by the operator, their site not
// revoked: withdrawn.json and sites.json are re-read when they change).
//
// Thread-safe: the loop thread lists and looks up, the registry thread adds. model_fps() is the
// loop thread's only.
namespace sb::coord {

class RegistryIndex {
public:
    RegistryIndex(const StorePaths& store, const Registry& registry,
                  ReloadingFile<SiteList>& sites);

    // Scans the registry and learns every version the audit log `log` recorded (accepted
    // "publish-commit" and "registry-recovered" records), so that no number is given twice;
    // records "registry-recovered" for each model the log does not show (a crash between the
    // registry rename and the audit append). Called once, before serving.
    Status load(const std::vector<audit::Record>& log, AuditRecorder& audit);

    // Why `entry` may not be listed or transferred ("" when it may): the operator withdrew it, or
    // its site was revoked. Fails closed: an unreadable allowlist or withdrawal list withdraws
    // all.
    std::string withdrawn_reason(const RegistryEntry& entry);
    // The versions that may be listed and transferred.
    std::vector<RegistryEntry> available();
    // `version` of `style` (whether withdrawn or not: the caller says why it is refused), or its
    // latest version that is not withdrawn when `version` is 0.
    std::optional<RegistryEntry> find(const std::string& style, int64_t version = 0);
    // The bases a transfer between `from` and `to` needs (none for models of their own): each
    // adapter's base, available (not withdrawn, its site not revoked). InvalidArgument when
    // either is a base (a base is not a style), NotFound when an adapter's base is unavailable.
    Result<std::vector<RegistryEntry>> transfer_bases(const RegistryEntry& from,
                                                      const RegistryEntry& to);
    // The frame rate of `entry`'s motions, from its manifest, read once per version; 0 when it
    // cannot be read (the transfer service checks again once it has the model). Loop thread.
    double model_fps(const RegistryEntry& entry);
    // The clip length `entry` was trained on (model_clip_frames), read once per version; 0 when
    // it cannot be read. Loop thread.
    int64_t model_clip_frames(const RegistryEntry& entry);

    // PermissionDenied when `style` belongs to a site other than `peer` (naming the owner and
    // why); OK when it is `peer`'s or free.
    Status check_owner(const std::string& style, const std::string& peer);
    // What the publication rules need to know of the registry for a bundle declared as `style`:
    // its assigned owner, every accepted version (copied into `registry`, which the context
    // points to) and the style's highest recorded version. The caller sets the clock fields.
    PublicationContext publication_context(const std::string& style,
                                           std::vector<RegistryEntry>& registry);
    // A commit of `style`/`version` was recorded: the number is used from now on, even if the
    // version never becomes visible.
    void reserve_version(const std::string& style, int64_t version);
    // A published version becomes visible.
    void add(const RegistryEntry& entry);
    // What `site` holds in the registry: its versions (withdrawn ones too) and their weights.
    SiteUsage site_usage(const std::string& site);

private:
    std::optional<std::string> assigned_owner(const std::string& style);

    const Registry& registry_;
    ReloadingFile<SiteList>& sites_;
    ReloadingFile<StyleAssignments> styles_;
    ReloadingFile<Withdrawals> withdrawals_;

    std::mutex mutex_;
    std::vector<RegistryEntry> entries_;  // guarded by mutex_
    // Highest version of each style ever recorded (registry or audit log), so a number is never
    // given twice, even when a recorded commit never became visible. Guarded by mutex_.
    std::map<std::string, int64_t> last_version_;
    // The frame rate of each model version's motions (model_fps; the loop thread's own).
    std::map<std::pair<std::string, int64_t>, double> fps_by_version_;
    std::map<std::pair<std::string, int64_t>, int64_t> clip_by_version_;  // the same, clips
};

}  // namespace sb::coord
