#include "coordinator/store/publish_policy.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/privacy/rdp.h"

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
    return {};
}

double recomputed_epsilon(const model::PrivacyRecord& record) {
    return privacy::epsilon_for(record.sample_rate, record.noise_multiplier, record.steps,
                                record.delta);
}

Status check_publish_policy(const PublishPolicy& policy, const model::Manifest& manifest) {
    const bool limited = policy.max_epsilon > 0;
    if (!manifest.privacy) {
        if (policy.require_dp || limited) {
            return Status::permission_denied(
                "the bundle has no differential-privacy record and this coordinator requires "
                "DP" +
                std::string(limited ? " with epsilon <= " + number(policy.max_epsilon) : "") +
                " (train with `site_trainer train --dp-epsilon E`)");
        }
        return {};
    }
    if (!limited) return {};
    const model::PrivacyRecord& record = *manifest.privacy;
    const double epsilon = std::max(record.epsilon, recomputed_epsilon(record));
    if (epsilon > policy.max_epsilon) {
        return Status::permission_denied(
            "the bundle's epsilon " + number(epsilon) + " per " + record.unit + " (delta " +
            number(record.delta) + ") exceeds this coordinator's max_epsilon " +
            number(policy.max_epsilon) + " (train with a smaller --dp-epsilon)");
    }
    return {};
}

std::string describe_privacy(const model::Manifest& manifest) {
    if (!manifest.privacy) return "none";
    const model::PrivacyRecord& r = *manifest.privacy;
    return number(r.epsilon) + " per " + r.unit + " (delta " + number(r.delta) + ")";
}

}  // namespace sb::coord
