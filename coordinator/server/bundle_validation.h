#pragma once

#include "coordinator/server/server.h"
#include "coordinator/store/publish_policy.h"

namespace sb::coord {

// The server's BundleValidator: bundle::check_bundle_dir on the staged files (signature by the
// site's registered key, strict manifest, canonical bytes, weights digest, tensors exactly as the
// architecture implies, no free text, finite values), then the privacy policy
// (publish_policy.h): a bundle outside it is refused with the reason. An adapter is accepted
// only when `store` holds its base (model_store.h find_base_dir) and it fits that base
// (bundle::check_adapter_base: name, content digest, architecture, layout, statistics); without a
// store every adapter is refused.
BundleValidator make_bundle_validator(PublishPolicy policy = {}, std::filesystem::path store = {});

}  // namespace sb::coord
