#include "common/motion/skeleton.h"

#include <cctype>
#include <set>

namespace sb::motion {

std::string_view channel_name(Channel channel) {
    switch (channel) {
        case Channel::kXposition:
            return "Xposition";
        case Channel::kYposition:
            return "Yposition";
        case Channel::kZposition:
            return "Zposition";
        case Channel::kXrotation:
            return "Xrotation";
        case Channel::kYrotation:
            return "Yrotation";
        case Channel::kZrotation:
            return "Zrotation";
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
        case Channel::kXrotation:
            return Axis::kX;
        case Channel::kYposition:
        case Channel::kYrotation:
            return Axis::kY;
        case Channel::kZposition:
        case Channel::kZrotation:
            return Axis::kZ;
    }
    return Axis::kX;
}

std::string_view up_axis_name(UpAxis up) {
    switch (up) {
        case UpAxis::kAuto:
            return "auto";
        case UpAxis::kY:
            return "Y";
        case UpAxis::kZ:
            return "Z";
        case UpAxis::kMinusY:
            return "-Y";
        case UpAxis::kMinusZ:
            return "-Z";
        case UpAxis::kX:
            return "X";
        case UpAxis::kMinusX:
            return "-X";
    }
    return "?";
}

Result<UpAxis> parse_up_axis(std::string_view text) {
    std::string key(text);
    for (char& c : key) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    if (!key.empty() && key[0] == '+') key.erase(0, 1);
    for (UpAxis up : {UpAxis::kAuto, UpAxis::kY, UpAxis::kZ, UpAxis::kMinusY, UpAxis::kMinusZ,
                      UpAxis::kX, UpAxis::kMinusX}) {
        std::string name(up_axis_name(up));
        for (char& c : name) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
        if (key == name) return up;
    }
    return Status::invalid_argument("up axis '" + std::string(text) +
                                    "' is not one of auto, y, z, -y, -z, x, -x");
}

Quat rotation_to_y_up(UpAxis up) {
    constexpr double kQuarter = kPi / 2;
    switch (up) {
        case UpAxis::kAuto:
        case UpAxis::kY:
            return Quat::identity();
        case UpAxis::kZ:
            return quat_from_axis_angle({1, 0, 0}, -kQuarter);
        case UpAxis::kMinusZ:
            return quat_from_axis_angle({1, 0, 0}, kQuarter);
        case UpAxis::kMinusY:
            return quat_from_axis_angle({1, 0, 0}, kPi);
        case UpAxis::kX:
            return quat_from_axis_angle({0, 0, 1}, kQuarter);
        case UpAxis::kMinusX:
            return quat_from_axis_angle({0, 0, 1}, -kQuarter);
    }
    return Quat::identity();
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
            return Status::invalid_argument("skeleton: joint " + std::to_string(i) +
                                            " has no name");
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
    if (file_up == UpAxis::kAuto) {
        return Status::invalid_argument("skeleton: file up axis must be a definite axis, not auto");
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
