#include "common/motion/mirror.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>

namespace sb::motion {
namespace {

// The local reflections a joint may carry: 0, 1, 2 negate that axis; 3 negates all three (the
// frame a "mirror behaviour" rig gives its right side: the left frame reflected, then turned
// half a turn about every axis).
constexpr int kReflections = 4;

Mat3 reflection(int code) {
    Mat3 m;
    for (int axis = 0; axis < 3; ++axis) {
        if (code == 3 || code == axis) m(axis, axis) = -1;
    }
    return m;
}

Vec3 reflect(int code, Vec3 v) {
    for (int axis = 0; axis < 3; ++axis) {
        if (code == 3 || code == axis) v[axis] = -v[axis];
    }
    return v;
}

constexpr int kWorldAxis = 0;  // S negates world x

bool is_upper(char c) { return std::isupper(static_cast<unsigned char>(c)) != 0; }

// Replaces the first `from` in `name` by `to`; false when absent.
bool swap_word(std::string& name, const std::string& from, const std::string& to) {
    size_t at = name.find(from);
    if (at == std::string::npos) return false;
    name.replace(at, from.size(), to);
    return true;
}

// The rotation L'_j = A L B with A, B axis reflections, as a quaternion.
Quat between_reflections(int a, const Quat& q, int b) {
    return quat_from_matrix(reflection(a) * matrix_from_quat(q) * reflection(b));
}

// (partner child offset, own child offset) pairs that M_j must map onto each other.
struct OffsetPairs {
    std::vector<std::pair<Vec3, Vec3>> pairs;
    double scale = 0;  // sum of the own offsets' lengths
};

}  // namespace

std::string other_side_name(const std::string& name) {
    std::string out = name;
    for (const auto& [a, b] : {std::pair<std::string, std::string>{"Left", "Right"},
                               {"left", "right"},
                               {"LEFT", "RIGHT"}}) {
        if (swap_word(out, a, b) || swap_word(out, b, a)) return out;
    }
    const size_t n = name.size();
    if (n >= 3 && (name[n - 2] == '_' || name[n - 2] == '.' || name[n - 2] == '-')) {
        const char side = name[n - 1];
        const char other = side == 'L'   ? 'R'
                           : side == 'R' ? 'L'
                           : side == 'l' ? 'r'
                           : side == 'r' ? 'l'
                                         : 0;
        if (other != 0) return name.substr(0, n - 1) + other;
    }
    if (n >= 3) {
        const char side = name[0];
        const char other = side == 'L'   ? 'R'
                           : side == 'R' ? 'L'
                           : side == 'l' ? 'r'
                           : side == 'r' ? 'l'
                                         : 0;
        if (other != 0 && (name[1] == '_' || is_upper(name[1]))) return other + name.substr(1);
    }
    return name;
}

Result<MirrorMap> make_mirror_map(const Motion& motion) {
    const Skeleton& skeleton = motion.skeleton;
    SB_RETURN_IF_ERROR(skeleton.validate());
    const int joints = skeleton.size();
    MirrorMap map;
    map.partner.assign(static_cast<size_t>(joints), -1);
    map.axis.assign(static_cast<size_t>(joints), -1);
    for (int j = 0; j < joints; ++j) {
        const std::string& name = skeleton.joints[static_cast<size_t>(j)].name;
        const std::string other = other_side_name(name);
        if (other == name) {
            map.partner[static_cast<size_t>(j)] = j;
            continue;
        }
        const int p = skeleton.find(other);
        if (p < 0) {
            return Status::invalid_argument("mirror: joint " + name +
                                            " names a side, but there is no joint " + other);
        }
        map.partner[static_cast<size_t>(j)] = p;
        if (j < p) ++map.pairs;
    }
    if (map.pairs == 0) {
        return Status::invalid_argument(
            "mirror: no left/right joint pairs in the skeleton (names with Left/Right, _L/_R, "
            "L_/R_ "
            "or l/r before a capital)");
    }
    for (int j = 0; j < joints; ++j) {
        const Joint& joint = skeleton.joints[static_cast<size_t>(j)];
        if (joint.parent < 0) continue;
        const int p = map.partner[static_cast<size_t>(j)];
        const int parent_of_partner = skeleton.joints[static_cast<size_t>(p)].parent;
        if (parent_of_partner != map.partner[static_cast<size_t>(joint.parent)]) {
            return Status::invalid_argument(
                "mirror: " + joint.name + " and " + skeleton.joints[static_cast<size_t>(p)].name +
                " hang from joints that are not each other's mirror image");
        }
    }

    // Offsets each joint's reflection must map: its children's (and End Site's) against its
    // partner's children's.
    auto offset_pairs = [&](int j) {
        OffsetPairs out;
        const int p = map.partner[static_cast<size_t>(j)];
        for (int c : skeleton.children(j)) {
            const int pc = map.partner[static_cast<size_t>(c)];
            const Vec3& own = skeleton.joints[static_cast<size_t>(c)].offset;
            out.pairs.emplace_back(skeleton.joints[static_cast<size_t>(pc)].offset, own);
            out.scale += norm(own);
        }
        const Joint& a = skeleton.joints[static_cast<size_t>(j)];
        const Joint& b = skeleton.joints[static_cast<size_t>(p)];
        if (a.end_site && b.end_site) {
            out.pairs.emplace_back(*b.end_site, *a.end_site);
            out.scale += norm(*a.end_site);
        }
        return out;
    };
    auto misfit = [](const OffsetPairs& pairs, int axis) {
        double sum = 0;
        for (const auto& [partner_offset, own] : pairs.pairs)
            sum += norm(reflect(axis, partner_offset) - own);
        return sum;
    };
    // How far the image's local rotations of j (and of its partner) stray from the original's.
    auto rotation_change = [&](int j, int axis) {
        const int frames = motion.frames();
        const int step = std::max(1, frames / 200);
        double sum = 0;
        for (int side : {j, map.partner[static_cast<size_t>(j)]}) {
            const int parent = skeleton.joints[static_cast<size_t>(side)].parent;
            const int parent_axis = parent < 0 ? kWorldAxis : map.axis[static_cast<size_t>(parent)];
            const int from = map.partner[static_cast<size_t>(side)];
            for (int t = 0; t < frames; t += step) {
                sum +=
                    angle_between(between_reflections(parent_axis, motion.rotation(t, from), axis),
                                  motion.rotation(t, side));
            }
        }
        return sum;
    };

    for (int j = 0; j < joints; ++j) {
        if (map.axis[static_cast<size_t>(j)] >= 0) continue;  // decided with its partner
        const int p = map.partner[static_cast<size_t>(j)];
        OffsetPairs pairs = offset_pairs(j);
        if (p != j) {
            OffsetPairs more = offset_pairs(p);
            pairs.pairs.insert(pairs.pairs.end(), more.pairs.begin(), more.pairs.end());
            pairs.scale += more.scale;
        }
        const double tolerance =
            2e-3 * static_cast<double>(pairs.pairs.size()) + 0.15 * pairs.scale;
        std::vector<int> fitting;
        for (int axis = 0; axis < kReflections; ++axis) {
            if (misfit(pairs, axis) <= tolerance) fitting.push_back(axis);
        }
        if (fitting.empty()) {
            double best = std::numeric_limits<double>::infinity();
            for (int axis = 0; axis < kReflections; ++axis)
                best = std::min(best, misfit(pairs, axis));
            return Status::invalid_argument(
                "mirror: the offsets below " + skeleton.joints[static_cast<size_t>(j)].name +
                " are not the mirror image of its partner's along any axis (closest misses by " +
                std::to_string(best * 1000) + " mm): the rig is not left-right symmetric");
        }
        int chosen = fitting.front();
        if (fitting.size() > 1 && motion.frames() > 0) {
            double best = std::numeric_limits<double>::infinity();
            for (int axis : fitting) {
                const double change = rotation_change(j, axis);
                if (change < best) {
                    best = change;
                    chosen = axis;
                }
            }
        }
        map.axis[static_cast<size_t>(j)] = chosen;
        map.axis[static_cast<size_t>(p)] = chosen;
        map.misfit_m += misfit(pairs, chosen);
    }
    return map;
}

Result<Motion> mirror_motion(const Motion& motion, const MirrorMap& map) {
    const Skeleton& skeleton = motion.skeleton;
    const int joints = skeleton.size();
    const size_t count = static_cast<size_t>(joints);
    if (map.partner.size() != count || map.axis.size() != count) {
        return Status::invalid_argument("mirror: the map is for " +
                                        std::to_string(map.partner.size()) +
                                        " joints, the motion has " + std::to_string(joints));
    }
    for (size_t j = 0; j < count; ++j) {
        if (map.partner[j] < 0 || map.partner[j] >= joints || map.axis[j] < 0 ||
            map.axis[j] >= kReflections)
            return Status::invalid_argument("mirror: the map does not fit this skeleton");
    }
    Motion out = motion;
    const int frames = motion.frames();
    for (int t = 0; t < frames; ++t) {
        out.root_position[static_cast<size_t>(t)] =
            reflect(kWorldAxis, motion.root_position[static_cast<size_t>(t)]);
        for (int j = 0; j < joints; ++j) {
            const size_t at = static_cast<size_t>(t) * count + static_cast<size_t>(j);
            const int parent = skeleton.joints[static_cast<size_t>(j)].parent;
            const int parent_axis = parent < 0 ? kWorldAxis : map.axis[static_cast<size_t>(parent)];
            const int from = map.partner[static_cast<size_t>(j)];
            out.local_rotation[at] = between_reflections(parent_axis, motion.rotation(t, from),
                                                         map.axis[static_cast<size_t>(j)]);
            if (!motion.local_translation.empty() && parent >= 0) {
                out.local_translation[at] =
                    reflect(parent_axis, motion.local_translation[static_cast<size_t>(t) * count +
                                                                  static_cast<size_t>(from)]);
            }
        }
    }
    make_sign_continuous(out);
    return out;
}

Result<Motion> mirror_motion(const Motion& motion) {
    SB_ASSIGN_OR_RETURN(MirrorMap map, make_mirror_map(motion));
    return mirror_motion(motion, map);
}

}  // namespace sb::motion
