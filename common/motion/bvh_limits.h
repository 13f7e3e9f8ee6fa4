#pragma once

#include <cstddef>
#include <cstdint>

// What the BVH reader accepts at most, in one place: BvhReadOptions (bvh.h) takes its defaults
// from here, and docs/security.md lists the same numbers.
// Each bound, when hit, gets an error that names it. They are sized from what motion capture
// needs, so that what a file can make the reader hold follows from them: a parse keeps one
// rotation (32 bytes) and, with position channels on non-root joints, one translation (24 bytes)
// per joint and frame line, so max_joint_frames bounds it by ~224 MB whatever the file says.
// Checked in the header (read_bvh_header, motion_size.h) as in the parse, before the frame lines
// are read when the header declares more, and as the lines are counted when it understates them.
namespace sb::motion::bvh_limits {

// Bytes of one file: an outer bound, since max_joint_frames comes first (4 M joint-frames of 6
// channels at 10 characters are 240 MB of text).
constexpr uint64_t kMaxBytes = uint64_t{1} << 30;  // bytes (1 GiB)
// Bytes of one line (a frame line of 512 joints with 6 channels at 12 characters is 37 KB).
constexpr size_t kMaxLineBytes = size_t{4} << 20;  // bytes (4 MiB)
// Joints of the hierarchy, static roots included (real rigs: 19 for mocapbank, 22 for LAFAN1 and
// Bandai-Namco, 31 for CMU, 55-65 for Mixamo and Rokoko with fingers, ~150 with a face).
constexpr int kMaxJoints = 512;  // joints
// Frame lines after 'Frame Time:' (30 minutes at 120 fps, 2 hours at 30 fps).
constexpr int64_t kMaxFrameLines = 216000;  // frame lines
// Joints times frame lines: what a parse stores (300 s at 120 fps of a 100-joint rig is 3.6 M;
// 30 minutes at 120 fps of the 22-joint Bandai-Namco rig is 4.75 M: split such a take).
constexpr int64_t kMaxJointFrames = 4000000;  // joint-frames (128 MB of rotations)
// Bytes of a joint name as a model publishes it (joint_names.h: exporters' namespaces stripped,
// letters, digits, '_', '-', '.' and single spaces; real rigs' longest: "RightHandMiddle3", 16).
constexpr size_t kMaxJointNameBytes = 32;  // bytes
// Lines read between two calls of BvhReadOptions::interrupted.
constexpr int64_t kInterruptLines = 4096;  // lines

}  // namespace sb::motion::bvh_limits
