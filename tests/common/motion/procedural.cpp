#include "tests/common/motion/procedural.h"

#include <cmath>

namespace sb::test {

using motion::Channel;
using motion::EulerOrder;
using motion::Joint;
using motion::Quat;
using motion::Skeleton;
using motion::Vec3;

namespace {

const std::vector<Channel> kRot = {Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};

void add(Skeleton& s, const std::string& name, const std::string& parent, Vec3 offset,
         std::optional<Vec3> end_site = std::nullopt) {
    Joint j;
    j.name = name;
    j.parent = parent.empty() ? -1 : s.find(parent);
    j.offset = offset;
    j.channels = kRot;
    j.end_site = end_site;
    s.joints.push_back(j);
}

}  // namespace

Skeleton humanoid_skeleton(double unit) {
    Skeleton s;
    s.file_unit_in_metres = unit;
    add(s, "Hips", "", {0, 0, 0});
    s.joints[0].channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                            Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
    add(s, "LeftUpLeg", "Hips", {0.09, -0.05, 0});
    add(s, "LeftLeg", "LeftUpLeg", {0, -0.42, 0});
    add(s, "LeftFoot", "LeftLeg", {0, -0.41, 0});
    add(s, "LeftToeBase", "LeftFoot", {0, -0.06, 0.13}, Vec3{0, 0, 0.05});
    add(s, "RightUpLeg", "Hips", {-0.09, -0.05, 0});
    add(s, "RightLeg", "RightUpLeg", {0, -0.42, 0});
    add(s, "RightFoot", "RightLeg", {0, -0.41, 0});
    add(s, "RightToeBase", "RightFoot", {0, -0.06, 0.13}, Vec3{0, 0, 0.05});
    add(s, "Spine", "Hips", {0, 0.1, 0});
    add(s, "Spine1", "Spine", {0, 0.15, 0});
    add(s, "Neck", "Spine1", {0, 0.2, 0});
    add(s, "Head", "Neck", {0, 0.1, 0}, Vec3{0, 0.18, 0});
    add(s, "LeftShoulder", "Spine1", {0.05, 0.17, 0});
    add(s, "LeftArm", "LeftShoulder", {0.13, 0, 0});
    add(s, "LeftForeArm", "LeftArm", {0.28, 0, 0});
    add(s, "LeftHand", "LeftForeArm", {0.25, 0, 0}, Vec3{0.08, 0, 0});
    add(s, "RightShoulder", "Spine1", {-0.05, 0.17, 0});
    add(s, "RightArm", "RightShoulder", {-0.13, 0, 0});
    add(s, "RightForeArm", "RightArm", {-0.28, 0, 0});
    add(s, "RightHand", "RightForeArm", {-0.25, 0, 0}, Vec3{-0.08, 0, 0});
    return s;
}

motion::Motion procedural_walk(const WalkOptions& o) {
    motion::Motion m;
    m.skeleton = humanoid_skeleton(o.unit);
    m.fps = o.fps;
    int j = m.skeleton.size();
    auto q = [](double z, double x, double y) {
        return motion::quat_from_euler(EulerOrder::kZXY, {z, x, y});
    };
    double heading = o.start_heading;
    Vec3 p{0.3, 0.93, -0.2};
    for (int t = 0; t < o.frames; ++t) {
        double time = t / o.fps;
        double phase = 2 * motion::kPi * o.cadence / 2 * time;  // one stride = two steps
        double s = std::sin(phase), c = std::cos(phase);
        m.root_position.push_back({p.x, 0.93 + 0.02 * std::cos(2 * phase), p.z});
        m.local_rotation.push_back(motion::quat_from_heading(heading) *
                                   q(0.03 * s, 0.08, 0.05 * s));
        double swing = 0.45 * s;
        for (int k = 1; k < j; ++k) {
            const std::string& name = m.skeleton.joints[static_cast<size_t>(k)].name;
            Quat r;
            if (name == "LeftUpLeg")
                r = q(0.02, -swing, 0);
            else if (name == "RightUpLeg")
                r = q(-0.02, swing, 0);
            else if (name == "LeftLeg")
                r = q(0, 0.5 * std::max(0.0, c) + 0.1, 0);
            else if (name == "RightLeg")
                r = q(0, 0.5 * std::max(0.0, -c) + 0.1, 0);
            else if (name == "LeftFoot")
                r = q(0, -0.2 * s, 0.02);
            else if (name == "RightFoot")
                r = q(0, 0.2 * s, -0.02);
            else if (name == "LeftArm")
                r = q(-1.2, 0.4 * s, 0.1);
            else if (name == "RightArm")
                r = q(1.2, -0.4 * s, -0.1);
            else if (name == "LeftForeArm")
                r = q(0, 0, 0.3 + 0.1 * c);
            else if (name == "RightForeArm")
                r = q(0, 0, -0.3 - 0.1 * c);
            else if (name == "Spine")
                r = q(0, 0.05, -0.08 * s);
            else if (name == "Head")
                r = q(0.02 * c, -0.05, 0.03 * s);
            r = motion::normalized(r);
            m.local_rotation.push_back(r);
        }
        // Advance along the heading (the rig faces +Z).
        double speed = o.speed * (1 + 0.1 * std::cos(2 * phase));
        p = p + motion::rotate(motion::quat_from_heading(heading), Vec3{0, 0, speed / o.fps});
        heading += o.turn_rate * (1 + 0.5 * std::sin(0.7 * time)) / o.fps;
    }
    if (o.reference_root) {
        motion::StaticRoot ref;
        ref.joint.name = "Reference";
        ref.joint.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                              Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
        m.skeleton.static_roots.push_back(ref);
    }
    return m;
}

}  // namespace sb::test
