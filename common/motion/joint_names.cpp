#include "common/motion/joint_names.h"

#include <cstdio>

#include "common/motion/bvh_limits.h"

namespace sb::motion {

namespace {

bool allowed(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-' || c == '.';
}

// The name as a message may quote it: at most 64 bytes, bytes outside printable ASCII as \xNN.
std::string quoted(std::string_view name) {
    std::string out = "'";
    for (size_t i = 0; i < name.size() && i < 64; ++i) {
        const unsigned char c = static_cast<unsigned char>(name[i]);
        if (c >= 0x20 && c < 0x7f && c != '\'') {
            out += static_cast<char>(c);
        } else {
            char hex[8];
            std::snprintf(hex, sizeof(hex), "\\x%02x", c);
            out += hex;
        }
    }
    if (name.size() > 64) out += "...";
    return out + "'";
}

}  // namespace

std::string published_joint_name(std::string_view file_name) {
    const size_t cut = file_name.find_last_of(":|");
    if (cut == std::string_view::npos || cut + 1 == file_name.size()) {
        return std::string(file_name);
    }
    return std::string(file_name.substr(cut + 1));
}

Status check_joint_name(std::string_view name) {
    std::string cause;
    if (name.empty()) {
        cause = "is empty";
    } else if (name.size() > bvh_limits::kMaxJointNameBytes) {
        cause = "is " + std::to_string(name.size()) + " bytes, more than " +
                std::to_string(bvh_limits::kMaxJointNameBytes);
    } else if (name.front() == ' ' || name.back() == ' ' ||
               name.find("  ") != std::string_view::npos) {
        cause = "has a space at its start or end or two in a row";
    } else {
        for (char c : name) {
            if (!allowed(c) && c != ' ') {
                cause = "holds a character other than letters, digits, '_', '-', '.' and spaces";
                break;
            }
        }
    }
    if (cause.empty()) return {};
    return Status::invalid_argument(
        "joint name " + quoted(name) + " " + cause +
        ": a model publishes its joint names, so each must be at most " +
        std::to_string(bvh_limits::kMaxJointNameBytes) +
        " bytes of letters, digits, '_', '-', '.' and single spaces (an exporter's namespace "
        "before ':' is dropped); rename it in every training file, e.g. to '" +
        suggested_joint_name(name) + "'");
}

std::string suggested_joint_name(std::string_view name) {
    std::string out;
    for (char c : name) {
        if (out.size() >= bvh_limits::kMaxJointNameBytes) break;
        if (c == ' ' || c == '\t') {
            if (!out.empty() && out.back() != ' ') out += ' ';
        } else {
            out += allowed(c) ? c : '_';
        }
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    return out.empty() ? std::string("joint") : out;
}

bool same_joint_name(std::string_view a, std::string_view b) {
    return a == b || published_joint_name(a) == published_joint_name(b);
}

}  // namespace sb::motion
