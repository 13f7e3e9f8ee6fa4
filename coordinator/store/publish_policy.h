#pragma once

#include <string>
#include <vector>

#include "common/model/manifest.h"
#include "common/util/status.h"

// What a coordinator requires of a bundle's privacy before it accepts it (coordinator.json:
// "max_epsilon", "require_dp", "require_audit"; set by `coordinator init`). Checked once per
// publication, after the bundle's signature and format (bundle_validation.cpp).
namespace sb::coord {

struct PublishPolicy {
    double max_epsilon = 0;   // > 0: refuse bundles whose DP epsilon exceeds it (or that have none)
    bool require_dp = false;  // refuse bundles without a DP record
    // refuse bundles without a passing signed audit summary (`site_trainer audit --out F`, then
    // `publish --audit F`; bundle_check has already verified it is of these weights and that its
    // verdict follows from its own numbers)
    bool require_audit = false;
    // Sites whose bases (kind "base": trained on public motion capture, with no DP record and no
    // audit) this coordinator accepts although it requires DP or an audit: the operator vouches
    // that these sites train bases on public data only (coordinator.json "base_sites",
    // `coordinator init --base-site NAME`). Without a DP or audit requirement any site may publish
    // a base, as any model.
    std::vector<std::string> base_sites;

    Status validate() const;
};

// How far below the epsilon its parameters give a record's own epsilon may be before the record
// counts as understating it (relative: rounding, an accountant of another build).
constexpr double kEpsilonTolerance = 1e-3;

// Ok, or why the manifest's bundle is refused (kPermissionDenied, naming the limit and the
// bundle's value). When the policy asks for DP (require_dp, or max_epsilon > 0) a bundle is
// refused without a privacy record, with a record whose standardization statistics are not
// covered (no `statistics` member: they were computed exactly, so its epsilon is of the weights
// alone), or with a record whose epsilon is below the one its parameters give under this build's
// accountant (by more than kEpsilonTolerance); with max_epsilon, the larger of the two must be
// within it. A policy that asks for nothing accepts any record (describe_privacy reports it).
Status check_publish_policy(const PublishPolicy& policy, const model::Manifest& manifest);

// The epsilon the record's own parameters give (common/privacy/rdp.h): the DP-SGD steps and,
// when the record has them, the statistics' releases, composed.
double recomputed_epsilon(const model::PrivacyRecord& record);
// What a record's guarantee is taken to be: the larger of its epsilon and recomputed_epsilon.
double effective_epsilon(const model::PrivacyRecord& record);

// "none" for a bundle without DP, else "<epsilon> per <unit> (delta <delta>)" with the
// effective epsilon, plus ", statistics not covered" when the record has no `statistics`.
std::string describe_privacy(const model::Manifest& manifest);
// "none" for a bundle without an audit summary, else "<verdict> (AUC <auc>, TPR <tpr> at FPR
// <fpr>, <flagged>/<samples> flagged)".
std::string describe_audit(const model::Manifest& manifest);

}  // namespace sb::coord
