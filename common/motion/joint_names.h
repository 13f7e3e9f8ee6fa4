#pragma once

#include <string>
#include <string_view>

#include "common/util/status.h"

// Joint names as a model publishes them. A bundle's manifest holds its reference skeleton, so
// every joint name of the first training file goes to the coordinator, and from there to every
// client that lists the models: a name is free text in a BVH file ("Patient_Jane_Doe" is a valid
// BVH joint name). So a model holds each name in its published form - the exporter's namespace
// stripped ("mixamorig:Hips" -> "Hips", "Armature|Hips" -> "Hips"), then at most
// bvh_limits::kMaxJointNameBytes (32) bytes of letters, digits, '_', '-', '.' and single spaces
// between words (3ds Max Biped's "Bip01 L Foot") - and training refuses a file whose names are
// not so, saying how to rename them. Files keep their own names: a motion matches a model when
// its names publish as the model's (same_joint_name), and a transfer's output carries the input's
// names.
namespace sb::motion {

// `file_name` without an exporter's namespace: the part after the last ':' or '|' (unchanged
// when there is none, or when nothing follows it).
std::string published_joint_name(std::string_view file_name);

// Ok when `name` is a published joint name (see above). InvalidArgument otherwise, naming it
// (quoted, cut at 64 bytes, non-printable bytes escaped) and saying how to rename it, with a name
// that would do (suggested_joint_name).
Status check_joint_name(std::string_view name);

// A name check_joint_name accepts, made from `name`: bytes outside the set become '_', runs of
// spaces one space, cut to 32 bytes; "joint" when nothing is left.
std::string suggested_joint_name(std::string_view name);

// true when `a` and `b` name the same joint once published ("mixamorig:Hips" and "Hips").
bool same_joint_name(std::string_view a, std::string_view b);

}  // namespace sb::motion
