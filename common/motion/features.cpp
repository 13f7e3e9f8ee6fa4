#include "common/motion/features.h"

namespace sb::motion {

namespace {
Status not_yet(const char* what) {
    return Status::internal(std::string(what) + ": not implemented yet (motion features land next)");
}
}  // namespace

Result<FeatureLayout> make_layout(const Skeleton&, const FeatureOptions&) { return not_yet("make_layout"); }
Result<EncodedMotion> encode_motion(const FeatureLayout&, const Motion&) { return not_yet("encode_motion"); }
Result<Motion> decode_motion(const FeatureLayout&, const EncodedMotion&, const Skeleton&) {
    return not_yet("decode_motion");
}
Result<Motion> decode_motion(const FeatureLayout&, const EncodedMotion&) { return not_yet("decode_motion"); }

}  // namespace sb::motion
