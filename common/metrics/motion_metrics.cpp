#include "common/metrics/motion_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace sb::metrics {
namespace {

void check_positions(std::span<const double> positions, size_t frames, size_t joints) {
    if (positions.size() != frames * joints * 3) {
        throw std::invalid_argument("motion metrics: expected " + std::to_string(frames) + " x " +
                                    std::to_string(joints) + " x 3 positions, got " +
                                    std::to_string(positions.size()));
    }
}

double norm3(double x, double y, double z) { return std::sqrt(x * x + y * y + z * z); }

}  // namespace

std::vector<double> dynamics_features(std::span<const double> positions, size_t frames,
                                      size_t joints, double fps) {
    check_positions(positions, frames, joints);
    std::vector<double> rows;
    if (frames < 3) return rows;
    rows.reserve((frames - 2) * 2 * joints);
    auto at = [&](size_t t, size_t j, size_t a) { return positions[(t * joints + j) * 3 + a]; };
    for (size_t t = 1; t + 1 < frames; ++t) {
        for (size_t j = 0; j < joints; ++j) {
            rows.push_back(fps * norm3(at(t + 1, j, 0) - at(t, j, 0), at(t + 1, j, 1) - at(t, j, 1),
                                       at(t + 1, j, 2) - at(t, j, 2)));
        }
        for (size_t j = 0; j < joints; ++j) {
            double acc[3];
            for (size_t a = 0; a < 3; ++a) {
                acc[a] = at(t + 1, j, a) - 2.0 * at(t, j, a) + at(t - 1, j, a);
            }
            rows.push_back(fps * fps * norm3(acc[0], acc[1], acc[2]));
        }
    }
    return rows;
}

std::vector<double> body_frame_positions(std::span<const double> positions, size_t frames,
                                         size_t joints, std::span<const double> headings) {
    check_positions(positions, frames, joints);
    if (headings.size() != frames) {
        throw std::invalid_argument("body_frame_positions: expected " + std::to_string(frames) +
                                    " headings, got " + std::to_string(headings.size()));
    }
    std::vector<double> out;
    if (joints < 2) return out;
    out.reserve(frames * (joints - 1) * 3);
    for (size_t t = 0; t < frames; ++t) {
        // A rotation by theta about +Y maps (x, z) to (x cos + z sin, -x sin + z cos); its
        // inverse uses -theta.
        const double c = std::cos(headings[t]), s = std::sin(headings[t]);
        const double* root = &positions[t * joints * 3];
        for (size_t j = 1; j < joints; ++j) {
            const double* p = &positions[(t * joints + j) * 3];
            const double x = p[0] - root[0], y = p[1] - root[1], z = p[2] - root[2];
            out.push_back(x * c - z * s);
            out.push_back(y);
            out.push_back(x * s + z * c);
        }
    }
    return out;
}

std::vector<double> hip_centred_poses(std::span<const double> positions, size_t frames,
                                      size_t joints, std::span<const int> frames_of_interest) {
    check_positions(positions, frames, joints);
    std::vector<double> rows;
    rows.reserve(frames_of_interest.size() * joints * 3);
    for (int frame : frames_of_interest) {
        if (frame < 0 || static_cast<size_t>(frame) >= frames) {
            throw std::invalid_argument("hip_centred_poses: frame " + std::to_string(frame) +
                                        " outside [0, " + std::to_string(frames) + ")");
        }
        const size_t t = static_cast<size_t>(frame);
        const double* root = &positions[t * joints * 3];
        for (size_t j = 0; j < joints; ++j) {
            for (size_t a = 0; a < 3; ++a)
                rows.push_back(positions[(t * joints + j) * 3 + a] - root[a]);
        }
    }
    return rows;
}

double mean_frame_l2(std::span<const float> a, std::span<const float> b, size_t frames,
                     size_t features) {
    if (a.size() != frames * features || b.size() != frames * features) {
        throw std::invalid_argument("mean_frame_l2: expected two [" + std::to_string(frames) +
                                    " x " + std::to_string(features) + "] motions, got " +
                                    std::to_string(a.size()) + " and " + std::to_string(b.size()) +
                                    " values");
    }
    if (frames == 0) return 0.0;
    double total = 0.0;
    for (size_t t = 0; t < frames; ++t) {
        double sq = 0.0;
        for (size_t f = 0; f < features; ++f) {
            const double d = static_cast<double>(a[t * features + f]) - b[t * features + f];
            sq += d * d;
        }
        total += std::sqrt(sq);
    }
    return total / static_cast<double>(frames);
}

double foot_skating(std::span<const double> positions, size_t frames, size_t joints,
                    std::span<const int> foot_joints, double fps, double height_threshold) {
    check_positions(positions, frames, joints);
    if (frames < 2 || foot_joints.empty()) return 0.0;
    for (int j : foot_joints) {
        if (j < 0 || static_cast<size_t>(j) >= joints) {
            throw std::invalid_argument("foot_skating: foot joint " + std::to_string(j) +
                                        " outside [0, " + std::to_string(joints) + ")");
        }
    }
    auto at = [&](size_t t, int j, size_t a) {
        return positions[(t * joints + static_cast<size_t>(j)) * 3 + a];
    };
    double ground = std::numeric_limits<double>::infinity();
    for (size_t t = 0; t < frames; ++t) {
        for (int j : foot_joints) ground = std::min(ground, at(t, j, 1));
    }
    double total = 0.0;
    for (size_t t = 0; t + 1 < frames; ++t) {
        for (int j : foot_joints) {
            const double height = at(t, j, 1) - ground;
            const double weight =
                std::clamp(2.0 - std::pow(2.0, height / height_threshold), 0.0, 1.0);
            const double dx = at(t + 1, j, 0) - at(t, j, 0);
            const double dz = at(t + 1, j, 2) - at(t, j, 2);
            total += weight * fps * std::sqrt(dx * dx + dz * dz);
        }
    }
    return total / static_cast<double>((frames - 1) * foot_joints.size());
}

MeanDynamics mean_dynamics(std::span<const double> rows, size_t joints) {
    const size_t width = 2 * joints;
    if (joints == 0 || rows.size() < width) return {};
    MeanDynamics mean;
    size_t count = 0;
    for (size_t r = 0; r + width <= rows.size(); r += width) {
        for (size_t j = 0; j < joints; ++j) {
            mean.speed += rows[r + j];
            mean.acceleration += rows[r + joints + j];
        }
        count += joints;
    }
    mean.speed /= static_cast<double>(count);
    mean.acceleration /= static_cast<double>(count);
    return mean;
}

double mean_point_distance(std::span<const double> a, std::span<const double> b) {
    const size_t points = std::min(a.size(), b.size()) / 3;
    if (points == 0) return 0.0;
    double total = 0.0;
    for (size_t k = 0; k < points; ++k) {
        const double dx = a[3 * k] - b[3 * k], dy = a[3 * k + 1] - b[3 * k + 1],
                     dz = a[3 * k + 2] - b[3 * k + 2];
        total += std::sqrt(dx * dx + dy * dy + dz * dz);
    }
    return total / static_cast<double>(points);
}

}  // namespace sb::metrics
