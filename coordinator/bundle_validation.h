#pragma once

#include "coordinator/server.h"

namespace sb::coord {

// The server's BundleValidator: bundle::check_bundle_dir on the staged files (signature by the
// site's registered key, strict manifest, canonical bytes, weights digest, tensors exactly as the
// architecture implies, no free text, finite values).
BundleValidator make_bundle_validator();

}  // namespace sb::coord
