#include "coordinator/server/bundle_validation.h"

#include "common/bundle/bundle_check.h"

namespace sb::coord {

BundleValidator make_bundle_validator(PublishPolicy policy) {
    return [policy](const std::filesystem::path& bundle_dir, const std::string& site,
                    const bundle::Ed25519PublicKey& site_key) -> Result<BundleFacts> {
        SB_ASSIGN_OR_RETURN(bundle::CheckedBundle checked,
                            bundle::check_bundle_dir(bundle_dir, site_key, site));
        SB_RETURN_IF_ERROR(check_publish_policy(policy, checked.manifest));
        BundleFacts facts;
        facts.style = checked.manifest.style;
        facts.site = checked.site;
        facts.published_at = checked.published_at;
        facts.manifest_sha256 = checked.manifest_sha256;
        facts.weights_sha256 = checked.weights_sha256;
        facts.weights_bytes = static_cast<int64_t>(checked.weights_bytes);
        facts.privacy = describe_privacy(checked.manifest);
        facts.audit = describe_audit(checked.manifest);
        return facts;
    };
}

}  // namespace sb::coord
