#include "coordinator/server/bundle_validation.h"

#include "common/bundle/bundle_check.h"
#include "common/util/fs.h"
#include "coordinator/store/model_store.h"

namespace sb::coord {

namespace {

// The base an adapter names must be in the store and be the one it was trained on.
Status check_base_in_store(const std::filesystem::path& store, const model::Manifest& adapter) {
    const model::AdapterRecord& record = *adapter.adapter;
    if (store.empty()) {
        return Status::invalid_argument("adapter '" + adapter.style +
                                        "': this coordinator holds no bases");
    }
    auto base_dir = find_base_dir(store / "models", record.base, record.base_sha256);
    if (!base_dir.ok()) {
        return Status::invalid_argument("adapter '" + adapter.style + "' of base '" + record.base +
                                        "' " + record.base_sha256.substr(0, 12) +
                                        ": the coordinator does not hold that base (publish it "
                                        "first, or train the adapter on a base it holds)");
    }
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(*base_dir / bundle::kManifestFile,
                                                          bundle::kMaxBundleManifestBytes));
    SB_ASSIGN_OR_RETURN(model::Manifest base, model::parse_manifest(text));
    return bundle::check_adapter_base(adapter, base);
}

}  // namespace

BundleValidator make_bundle_validator(PublishPolicy policy, std::filesystem::path store) {
    return [policy, store](const std::filesystem::path& bundle_dir, const std::string& site,
                           const bundle::Ed25519PublicKey& site_key) -> Result<BundleFacts> {
        SB_ASSIGN_OR_RETURN(bundle::CheckedBundle checked,
                            bundle::check_bundle_dir(bundle_dir, site_key, site));
        if (checked.manifest.kind == model::ModelKind::kAdapter) {
            SB_RETURN_IF_ERROR(check_base_in_store(store, checked.manifest));
        }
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
        facts.kind = std::string(model::model_kind_name(checked.manifest.kind));
        if (checked.manifest.adapter) {
            facts.base = checked.manifest.adapter->base;
            facts.base_sha256 = checked.manifest.adapter->base_sha256;
        } else if (checked.manifest.kind == model::ModelKind::kBase) {
            facts.base_sha256 = model::base_digest(checked.manifest);
        }
        return facts;
    };
}

}  // namespace sb::coord
