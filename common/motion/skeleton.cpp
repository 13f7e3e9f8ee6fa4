#include "common/motion/skeleton.h"

#include <set>

namespace sb::motion {

std::string_view channel_name(Channel channel) {
    switch (channel) {
        case Channel::kXposition: return "Xposition";
        case Channel::kYposition: return "Yposition";
        case Channel::kZposition: return "Zposition";
        case Channel::kXrotation: return "Xrotation";
        case Channel::kYrotation: return "Yrotation";
        case Channel::kZrotation: return "Zrotation";
    }
    return "?";
}

bool is_position(Channel channel) {
    return channel == Channel::kXposition || channel == Channel::kYposition ||
           channel == Channel::kZposition;
}

Axis channel_axis(Channel channel) {
    switch (channel) {
        case Channel::kXposition:
        case Channel::kXrotation: return Axis::kX;
        case Channel::kYposition:
        case Channel::kYrotation: return Axis::kY;
        case Channel::kZposition:
        case Channel::kZrotation: return Axis::kZ;
    }
    return Axis::kX;
}

int Skeleton::find(std::string_view name) const {
    for (size_t i = 0; i < joints.size(); ++i) {
        if (joints[i].name == name) return static_cast<int>(i);
    }
    return -1;
}

std::vector<int> Skeleton::children(int index) const {
    std::vector<int> out;
    for (size_t i = 0; i < joints.size(); ++i) {
        if (joints[i].parent == index) out.push_back(static_cast<int>(i));
    }
    return out;
}

int Skeleton::channel_count() const {
    size_t n = 0;
    for (const StaticRoot& s : static_roots) n += s.joint.channels.size();
    for (const Joint& j : joints) n += j.channels.size();
    return static_cast<int>(n);
}

Status Skeleton::validate() const {
    if (joints.empty()) return Status::invalid_argument("skeleton has no joints");
    if (joints[0].parent != -1) {
        return Status::invalid_argument("skeleton: joint 0 '" + joints[0].name +
                                        "' must be the root (parent -1)");
    }
    std::set<std::string_view> names;
    for (size_t i = 0; i < joints.size(); ++i) {
        const Joint& j = joints[i];
        if (j.name.empty()) {
            return Status::invalid_argument("skeleton: joint " + std::to_string(i) + " has no name");
        }
        if (!names.insert(j.name).second) {
            return Status::invalid_argument("skeleton: two joints are named '" + j.name + "'");
        }
        if (i > 0 && (j.parent < 0 || j.parent >= static_cast<int>(i))) {
            return Status::invalid_argument("skeleton: joint " + std::to_string(i) + " '" + j.name +
                                            "' has parent " + std::to_string(j.parent) +
                                            " (parents must come before their children)");
        }
        std::set<Channel> seen;
        for (Channel c : j.channels) {
            if (!seen.insert(c).second) {
                return Status::invalid_argument("skeleton: joint '" + j.name + "' lists " +
                                                std::string(channel_name(c)) + " twice");
            }
        }
    }
    if (!(file_unit_in_metres > 0)) {
        return Status::invalid_argument("skeleton: file unit must be positive");
    }
    return {};
}

std::vector<Vec3> rest_positions(const Skeleton& skeleton) {
    std::vector<Vec3> out(skeleton.joints.size());
    for (size_t i = 0; i < skeleton.joints.size(); ++i) {
        const Joint& j = skeleton.joints[i];
        out[i] = j.parent < 0 ? Vec3{} : out[static_cast<size_t>(j.parent)] + j.offset;
    }
    return out;
}

}  // namespace sb::motion
