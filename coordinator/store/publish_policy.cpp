#include "coordinator/store/publish_policy.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/privacy/rdp.h"
#include "common/util/names.h"

namespace sb::coord {

namespace {

std::string number(double value) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.4g", value);
    return text;
}

}  // namespace

Status PublishPolicy::validate() const {
    if (!(max_epsilon >= 0 && max_epsilon <= 1e6)) {
        return Status::invalid_argument("max_epsilon must be in [0, 1e6] (0: no limit)");
    }
    for (const std::string& site : base_sites) {
        SB_RETURN_IF_ERROR(util::check_name(site, "base site"));
    }
    return {};
}

double recomputed_epsilon(const model::PrivacyRecord& record) {
    std::vector<privacy::AccountedPhase> phases = {
        {record.sample_rate, record.noise_multiplier, record.steps}};
    for (const auto& [sigma, releases] : model::release_phases(record)) {
        phases.push_back({1.0, sigma, releases});
    }
    return privacy::epsilon_for(phases, record.delta);
}

double effective_epsilon(const model::PrivacyRecord& record) {
    return std::max(record.epsilon, recomputed_epsilon(record));
}

Status check_publish_policy(const PublishPolicy& policy, const model::Manifest& manifest) {
    if (manifest.kind == model::ModelKind::kBase) {
        const bool strict = policy.require_audit || policy.require_dp || policy.max_epsilon > 0;
        const std::string site = manifest.site.value_or("");
        if (!strict || std::find(policy.base_sites.begin(), policy.base_sites.end(), site) !=
                           policy.base_sites.end()) {
            return {};
        }
        return Status::permission_denied(
            "a base carries no DP record or audit, and this coordinator requires them of every "
            "bundle except the bases of sites its operator lists as training on public data only "
            "(site '" +
            site +
            "' is not one: `coordinator init --base-site NAME`, coordinator.json base_sites)");
    }
    if (policy.require_audit && (!manifest.audit || manifest.audit->verdict != "pass")) {
        return Status::permission_denied(
            std::string(manifest.audit ? "the bundle's signed audit summary failed"
                                       : "the bundle has no signed audit summary") +
            " and this coordinator requires a passing one (run `site_trainer audit --out FILE` "
            "and `site_trainer publish --audit FILE`)");
    }
    const bool limited = policy.max_epsilon > 0;
    const bool asks_dp = policy.require_dp || limited;
    if (!manifest.privacy) {
        if (asks_dp) {
            return Status::permission_denied(
                "the bundle has no differential-privacy record and this coordinator requires "
                "DP" +
                std::string(limited ? " with epsilon <= " + number(policy.max_epsilon) : "") +
                " (train with `site_trainer train --dp-epsilon E`)");
        }
        return {};
    }
    if (!asks_dp) return {};
    const model::PrivacyRecord& record = *manifest.privacy;
    // An adapter publishes no statistics of its own: it carries its base's, computed from public
    // data, and the validator refuses one whose statistics differ from its base's
    // (model::describe_base_mismatch). Its record covers the whole published update.
    const bool own_statistics = manifest.kind != model::ModelKind::kAdapter;
    if (own_statistics && !record.statistics) {
        return Status::permission_denied(
            "the bundle's standardization statistics are not covered by its differential-privacy "
            "record (no 'statistics' member: they were computed exactly, so its epsilon " +
            number(record.epsilon) +
            " is of the weights alone) and this coordinator requires DP (train again with "
            "`site_trainer train --dp-epsilon E`, which releases them under DP)");
    }
    const double recomputed = recomputed_epsilon(record);
    if (record.epsilon < recomputed * (1 - kEpsilonTolerance)) {
        return Status::permission_denied(
            "the bundle's privacy record understates its epsilon: it says " +
            number(record.epsilon) + " per " + record.unit +
            ", its own parameters (steps, "
            "sampling rate, noise, statistics' releases) give " +
            number(recomputed) + " (delta " + number(record.delta) +
            "), and this coordinator requires DP (publish the record train wrote)");
    }
    if (!limited) return {};
    const double epsilon = std::max(record.epsilon, recomputed);
    if (epsilon > policy.max_epsilon) {
        return Status::permission_denied(
            "the bundle's epsilon " + number(epsilon) + " per " + record.unit + " (delta " +
            number(record.delta) + ") exceeds this coordinator's max_epsilon " +
            number(policy.max_epsilon) + " (train with a smaller --dp-epsilon)");
    }
    return {};
}

std::string describe_audit(const model::Manifest& manifest) {
    if (!manifest.audit) return "none";
    const model::AuditRecord& a = *manifest.audit;
    return a.verdict + " (AUC " + number(a.auc) + ", TPR " + number(a.tpr) + " at FPR " +
           number(a.fpr) + ", " + std::to_string(a.nn_flagged) + "/" + std::to_string(a.samples) +
           " flagged)";
}

std::string describe_privacy(const model::Manifest& manifest) {
    if (!manifest.privacy) return "none";
    const model::PrivacyRecord& r = *manifest.privacy;
    return number(effective_epsilon(r)) + " per " + r.unit + " (delta " + number(r.delta) + ")" +
           (r.statistics || manifest.kind == model::ModelKind::kAdapter
                ? ""
                : ", statistics not covered");
}

}  // namespace sb::coord
