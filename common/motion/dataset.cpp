#include "common/motion/dataset.h"

namespace sb::motion {

namespace {
Status not_yet(const char* what) {
    return Status::internal(std::string(what) + ": not implemented yet (motion dataset lands next)");
}
}  // namespace

Result<Dataset> scan_clips(const std::filesystem::path&, const ClipOptions&, const FileVisitor&) {
    return not_yet("scan_clips");
}
Result<Dataset> load_clips(const std::filesystem::path&, const ClipOptions&) { return not_yet("load_clips"); }

}  // namespace sb::motion
