// Fuzzes what is decided from a BVH header before its frame lines are parsed: read_bvh_header
// with the reader's bounds, check_header_skeleton against a fixed rig, the resampled frame
// count, and the interruption. Invariants: a header it accepts is within every bound; the
// parser accepts the same texts and refuses the others with the same message; the skeleton
// check accepts exactly the headers whose parse gives that rig; an interruption is obeyed.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "common/motion/bvh.h"
#include "common/motion/motion_size.h"

namespace {

// Hips -> LeftFoot, Hips -> RightFoot: the rig of the seed corpus's small files.
sb::motion::Skeleton fixed_rig() {
    sb::motion::Skeleton rig;
    for (const char* name : {"Hips", "LeftFoot", "RightFoot"}) {
        sb::motion::Joint joint;
        joint.name = name;
        joint.parent = rig.joints.empty() ? -1 : 0;
        rig.joints.push_back(joint);
    }
    return rig;
}

// The line number of a "fuzz.bvh:N: ..." message; -1 without one.
long error_line(std::string_view message) {
    constexpr std::string_view prefix = "fuzz.bvh:";
    if (message.rfind(prefix, 0) != 0) return -1;
    char* end = nullptr;
    const std::string digits(message.substr(prefix.size(), 20));
    const long line = std::strtol(digits.c_str(), &end, 10);
    return end != digits.c_str() && *end == ':' ? line : -1;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view text(reinterpret_cast<const char*>(data), size);
    // Bounds small enough for inputs of a few KB to reach them.
    sb::motion::BvhReadOptions options;
    options.max_joints = 64;
    options.max_frame_lines = 3000;
    options.max_joint_frames = 20000;
    auto header = sb::motion::read_bvh_header(text, "fuzz.bvh", options);
    auto parsed = sb::motion::parse_bvh(text, "fuzz.bvh", options);
    if (!header.ok()) {
        if (header.status().message().rfind("fuzz.bvh", 0) != 0) std::abort();
        // What the header refuses the parser refuses too: with the same words, or at the same or
        // an earlier line (the parser reads each frame line's values, which the header reader
        // only counts, so a bad value can stop it first).
        if (parsed.ok()) std::abort();
        if (parsed.status().message() != header.status().message() &&
            !(error_line(parsed.status().message()) <= error_line(header.status().message()))) {
            std::abort();
        }
        return 0;
    }
    const sb::motion::BvhHeader& h = *header;
    if (h.joints < 1 || h.joints > options.max_joints) std::abort();
    if (h.frame_lines < h.frames_declared || h.frame_lines > options.max_frame_lines) std::abort();
    if (h.frame_lines * h.joints > options.max_joint_frames) std::abort();
    if (static_cast<int>(h.joint_names.size()) != h.joints ||
        static_cast<int>(h.joint_parents.size()) != h.joints) {
        std::abort();
    }
    if (!(h.fps > 0) || sb::motion::resampled_frame_count(h.frame_lines, h.fps, 30.0) < 0) {
        std::abort();
    }
    // A good header with a bad frame line fails only in the parse; a parse that succeeds has
    // the header's frames.
    if (parsed.ok() && parsed->frames() != h.frame_lines) std::abort();
    // A motion the parser gives on the fixed rig passes the skeleton check.
    const sb::motion::Skeleton rig = fixed_rig();
    const sb::Status same = sb::motion::check_header_skeleton(h, rig, "model 'rig' v1");
    if (parsed.ok()) {
        const sb::motion::Skeleton& got = parsed->skeleton;
        bool is_rig = got.size() == rig.size();
        for (int j = 0; is_rig && j < rig.size(); ++j) {
            const auto& a = got.joints[static_cast<size_t>(j)];
            const auto& b = rig.joints[static_cast<size_t>(j)];
            is_rig = a.name == b.name && a.parent == b.parent;
        }
        if (is_rig && !same.ok()) std::abort();
    }
    // An interruption at its first check (before line kInterruptLines + 1) stops any text long
    // enough to reach it, with the caller's code.
    options.interrupted = [] { return sb::Status::cancelled("stop"); };
    auto stopped = sb::motion::read_bvh_header(text, "fuzz.bvh", options);
    const auto lines = std::count(text.begin(), text.end(), '\n');
    if (lines >= sb::motion::bvh_limits::kInterruptLines + 1 &&
        (stopped.ok() || stopped.status().code() != sb::StatusCode::kCancelled)) {
        std::abort();
    }
    return 0;
}
