#include "common/metrics/posture.h"

#include <stdexcept>

namespace sb::metrics {

namespace {

double squared_distance(std::span<const double> a, std::span<const double> b) {
    double d = 0.0;
    for (size_t k = 0; k < a.size(); ++k) d += (a[k] - b[k]) * (a[k] - b[k]);
    return d;
}

}  // namespace

std::vector<double> mean_pose(std::span<const double> poses, size_t frames, size_t width) {
    std::vector<double> mean(width, 0.0);
    if (frames == 0) return mean;
    for (size_t t = 0; t < frames; ++t) {
        for (size_t k = 0; k < width; ++k) mean[k] += poses[t * width + k];
    }
    for (double& v : mean) v /= static_cast<double>(frames);
    return mean;
}

NearestCentroid::NearestCentroid(std::vector<std::vector<std::vector<double>>> samples)
    : samples_(std::move(samples)) {
    for (const auto& own : samples_) {
        if (own.empty()) throw std::invalid_argument("NearestCentroid: a class has no sample");
        std::vector<double> c(own.front().size(), 0.0);
        for (const auto& p : own) {
            if (p.size() != c.size() || (!centroids_.empty() && p.size() != centroids_[0].size())) {
                throw std::invalid_argument("NearestCentroid: postures of different widths");
            }
            for (size_t k = 0; k < c.size(); ++k) c[k] += p[k];
        }
        for (double& v : c) v /= static_cast<double>(own.size());
        centroids_.push_back(std::move(c));
    }
}

size_t NearestCentroid::nearest(std::span<const double> posture, size_t own,
                                const std::vector<double>& own_centroid) const {
    size_t best = 0;
    double best_d = 0.0;
    for (size_t c = 0; c < centroids_.size(); ++c) {
        const double d = squared_distance(posture, c == own ? own_centroid : centroids_[c]);
        if (c == 0 || d < best_d) best = c, best_d = d;
    }
    return best;
}

size_t NearestCentroid::classify(std::span<const double> posture) const {
    return nearest(posture, centroids_.size(), {});
}

double NearestCentroid::leave_one_out_accuracy(size_t c) const {
    const auto& own = samples_.at(c);
    if (own.size() < 2) return 0.0;
    const double n = static_cast<double>(own.size());
    int correct = 0;
    std::vector<double> held(centroids_[c].size());
    for (const auto& posture : own) {
        for (size_t k = 0; k < held.size(); ++k) {
            held[k] = (centroids_[c][k] * n - posture[k]) / (n - 1.0);
        }
        correct += nearest(posture, c, held) == c;
    }
    return static_cast<double>(correct) / n;
}

}  // namespace sb::metrics
