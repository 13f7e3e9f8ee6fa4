#include "common/motion/motion.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "common/motion/motion_size.h"

namespace sb::motion {

Vec3 Motion::translation(int frame, int joint) const {
    if (!local_translation.empty()) {
        return local_translation[static_cast<size_t>(frame) * skeleton.joints.size() +
                                 static_cast<size_t>(joint)];
    }
    return skeleton.joints[static_cast<size_t>(joint)].offset;
}

Status Motion::validate() const {
    SB_RETURN_IF_ERROR(skeleton.validate());
    if (!(fps > 0) || !std::isfinite(fps)) {
        return Status::invalid_argument("motion: fps must be positive, got " + std::to_string(fps));
    }
    size_t t = root_position.size();
    size_t j = skeleton.joints.size();
    if (local_rotation.size() != t * j) {
        return Status::invalid_argument("motion: " + std::to_string(local_rotation.size()) +
                                        " rotations for " + std::to_string(t) + " frames x " +
                                        std::to_string(j) + " joints");
    }
    if (!local_translation.empty() && local_translation.size() != t * j) {
        return Status::invalid_argument("motion: " + std::to_string(local_translation.size()) +
                                        " translations for " + std::to_string(t) + " frames x " +
                                        std::to_string(j) + " joints");
    }
    for (size_t i = 0; i < t; ++i) {
        const Vec3& p = root_position[i];
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
            return Status::invalid_argument("motion: root position of frame " + std::to_string(i) +
                                            " is not finite");
        }
    }
    for (size_t i = 0; i < local_rotation.size(); ++i) {
        const Quat& q = local_rotation[i];
        double n = std::sqrt(dot(q, q));
        if (!std::isfinite(n) || std::fabs(n - 1) > 1e-6) {
            return Status::invalid_argument("motion: rotation of frame " + std::to_string(i / j) +
                                            ", joint '" + skeleton.joints[i % j].name +
                                            "' is not a unit quaternion");
        }
    }
    for (size_t i = 0; i < local_translation.size(); ++i) {
        const Vec3& p = local_translation[i];
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
            return Status::invalid_argument("motion: translation of frame " +
                                            std::to_string(i / j) + ", joint '" +
                                            skeleton.joints[i % j].name + "' is not finite");
        }
    }
    return {};
}

namespace {

void fk_frame(const Motion& motion, int frame, Vec3* positions, Quat* rotations) {
    const auto& joints = motion.skeleton.joints;
    for (size_t j = 0; j < joints.size(); ++j) {
        const Quat& local = motion.rotation(frame, static_cast<int>(j));
        int parent = joints[j].parent;
        if (parent < 0) {
            positions[j] = motion.root_position[static_cast<size_t>(frame)];
            rotations[j] = local;
        } else {
            size_t p = static_cast<size_t>(parent);
            positions[j] =
                positions[p] + rotate(rotations[p], motion.translation(frame, static_cast<int>(j)));
            rotations[j] = normalized(rotations[p] * local);
        }
    }
}

}  // namespace

std::vector<Vec3> forward_kinematics(const Motion& motion) {
    size_t j = static_cast<size_t>(motion.joints());
    std::vector<Vec3> positions(static_cast<size_t>(motion.frames()) * j);
    std::vector<Quat> rotations(j);
    for (int t = 0; t < motion.frames(); ++t) {
        fk_frame(motion, t, positions.data() + static_cast<size_t>(t) * j, rotations.data());
    }
    return positions;
}

std::vector<Vec3> forward_kinematics_frame(const Motion& motion, int frame) {
    std::vector<Vec3> positions(static_cast<size_t>(motion.joints()));
    std::vector<Quat> rotations(positions.size());
    fk_frame(motion, frame, positions.data(), rotations.data());
    return positions;
}

std::vector<Quat> world_rotations_frame(const Motion& motion, int frame) {
    std::vector<Vec3> positions(static_cast<size_t>(motion.joints()));
    std::vector<Quat> rotations(positions.size());
    fk_frame(motion, frame, positions.data(), rotations.data());
    return rotations;
}

Result<MotionError> measure_motion_error(const Motion& a, const Motion& b) {
    if (a.frames() != b.frames() || a.joints() != b.joints()) {
        return Status::invalid_argument("cannot compare motions of " + std::to_string(a.frames()) +
                                        " x " + std::to_string(a.joints()) + " and " +
                                        std::to_string(b.frames()) + " x " +
                                        std::to_string(b.joints()) + " frames x joints");
    }
    MotionError e;
    size_t t_count = static_cast<size_t>(a.frames());
    size_t j_count = static_cast<size_t>(a.joints());
    if (t_count == 0) return e;
    auto pa = forward_kinematics(a);
    auto pb = forward_kinematics(b);
    double joint_sum = 0, root_sum = 0;
    for (size_t t = 0; t < t_count; ++t) {
        double root = 100 * norm(a.root_position[t] - b.root_position[t]);
        root_sum += root;
        e.root_max_cm = std::max(e.root_max_cm, root);
        for (size_t j = 1; j < j_count; ++j) {
            Vec3 ra = pa[t * j_count + j] - pa[t * j_count];
            Vec3 rb = pb[t * j_count + j] - pb[t * j_count];
            double d = 1000 * norm(ra - rb);
            joint_sum += d;
            e.joint_max_mm = std::max(e.joint_max_mm, d);
        }
    }
    e.root_mean_cm = root_sum / static_cast<double>(t_count);
    if (j_count > 1) e.joint_mean_mm = joint_sum / static_cast<double>(t_count * (j_count - 1));
    return e;
}

void make_sign_continuous(Motion& motion) {
    size_t j = static_cast<size_t>(motion.joints());
    for (size_t t = 1; t < static_cast<size_t>(motion.frames()); ++t) {
        for (size_t k = 0; k < j; ++k) {
            Quat& q = motion.local_rotation[t * j + k];
            q = same_hemisphere(q, motion.local_rotation[(t - 1) * j + k]);
        }
    }
}

int64_t resampled_frame_count(int64_t frames, double fps_in, double fps_out) {
    if (frames <= 0) return 0;
    // Every output instant k / fps_out that lies inside [0, duration]; the epsilon keeps the last
    // source instant when the durations match exactly (120 -> 30 fps: frame 4k -> frame k).
    const double duration = static_cast<double>(frames - 1) / fps_in;
    return static_cast<int64_t>(std::floor(duration * fps_out + 1e-6)) + 1;
}

Result<Motion> resample(const Motion& motion, double fps) {
    if (!(fps > 0) || !std::isfinite(fps)) {
        return Status::invalid_argument("resample: target fps must be positive, got " +
                                        std::to_string(fps));
    }
    SB_RETURN_IF_ERROR(motion.validate());
    Motion out;
    out.skeleton = motion.skeleton;
    out.fps = fps;
    int frames_in = motion.frames();
    if (frames_in == 0) return out;
    int frames_out = static_cast<int>(resampled_frame_count(frames_in, motion.fps, fps));
    size_t j = static_cast<size_t>(motion.joints());
    bool translated = !motion.local_translation.empty();
    out.root_position.reserve(static_cast<size_t>(frames_out));
    out.local_rotation.reserve(static_cast<size_t>(frames_out) * j);
    if (translated) out.local_translation.reserve(static_cast<size_t>(frames_out) * j);
    for (int k = 0; k < frames_out; ++k) {
        double source = k * motion.fps / fps;  // fractional source frame
        int a = static_cast<int>(std::floor(source + 1e-9));
        if (a >= frames_in - 1) a = frames_in - 1;
        double u = source - a;
        if (u < 1e-9 || a == frames_in - 1) u = 0;
        int b = std::min(a + 1, frames_in - 1);
        size_t ia = static_cast<size_t>(a), ib = static_cast<size_t>(b);
        out.root_position.push_back(lerp(motion.root_position[ia], motion.root_position[ib], u));
        for (size_t q = 0; q < j; ++q) {
            out.local_rotation.push_back(
                slerp(motion.local_rotation[ia * j + q], motion.local_rotation[ib * j + q], u));
            if (translated) {
                out.local_translation.push_back(lerp(motion.local_translation[ia * j + q],
                                                     motion.local_translation[ib * j + q], u));
            }
        }
    }
    make_sign_continuous(out);
    return out;
}

}  // namespace sb::motion
