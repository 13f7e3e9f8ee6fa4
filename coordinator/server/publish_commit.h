#pragma once

#include <chrono>

#include "common/net/identity.h"
#include "common/util/clock.h"
#include "coordinator/server/audit_recorder.h"
#include "coordinator/server/job_queue.h"
#include "coordinator/server/limits.h"
#include "coordinator/server/registry_index.h"
#include "coordinator/server/replies.h"
#include "coordinator/server/server.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/uploads.h"

// The registry thread's work: a staged upload becomes a registry version, or is refused and
// discarded. In order: the upload is complete and its digest matches, its site is registered and
// not revoked, the bundle validates against the site's key (BundleValidator), the publication
// rules (coordinator/store/publication.h) give it a version; then the accepted record is
// written, and only after it the version becomes visible. The reply is a signed receipt.
namespace sb::coord {

class PublishCommitter {
public:
    // References must outlive the committer; `identity` signs the receipts.
    PublishCommitter(UploadArea& uploads, ReloadingFile<SiteList>& sites, RegistryIndex& index,
                     Registry& registry, AuditRecorder& audit, const net::SecretIdentity& identity,
                     BundleValidator validate_bundle, std::chrono::seconds max_clock_skew,
                     const ServerLimits& limits, const util::Clock& clock);

    // Commits `job`'s upload; the reply to send to its peer. Registry thread only.
    Outgoing commit(const CommitJob& job);

private:
    UploadArea& uploads_;
    ReloadingFile<SiteList>& sites_;
    RegistryIndex& index_;
    Registry& registry_;
    AuditRecorder& audit_;
    const net::SecretIdentity& identity_;
    BundleValidator validate_bundle_;
    std::chrono::seconds max_clock_skew_;
    const ServerLimits& limits_;  // the per-site quotas
    const util::Clock& clock_;    // the calendar time a manifest's signing time is checked against
};

}  // namespace sb::coord
