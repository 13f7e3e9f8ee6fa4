#pragma once

#include <cstddef>
#include <span>
#include <vector>

// The path-free posture classifier of the evaluation (examples/evaluate): a motion's posture is
// its mean body-frame pose, and it is labelled with the style whose reference postures' mean is
// nearest. Over plain arrays; poses in any unit, frame-major.
namespace sb::metrics {

// The mean over `frames` of per-frame poses ([frames * width], frame-major): [width]. All zeros
// for 0 frames.
std::vector<double> mean_pose(std::span<const double> poses, size_t frames, size_t width);

// Nearest-centroid classification of postures: each class's centroid is the mean of its
// samples, and a posture gets the class of the nearest centroid (Euclidean; the lower index on a
// tie).
class NearestCentroid {
public:
    NearestCentroid() = default;
    // samples[c]: the postures of class c, all of one width. Throws std::invalid_argument when a
    // class has no sample or the widths differ.
    explicit NearestCentroid(std::vector<std::vector<std::vector<double>>> samples);

    size_t classes() const { return centroids_.size(); }
    const std::vector<double>& centroid(size_t c) const { return centroids_.at(c); }
    // The class of the nearest centroid.
    size_t classify(std::span<const double> posture) const;
    // The share of class c's samples classified as c when each is left out of c's own centroid
    // (the other centroids unchanged); 0 when c has fewer than 2 samples.
    double leave_one_out_accuracy(size_t c) const;

private:
    size_t nearest(std::span<const double> posture, size_t own,
                   const std::vector<double>& own_centroid) const;

    std::vector<std::vector<std::vector<double>>> samples_;
    std::vector<std::vector<double>> centroids_;
};

}  // namespace sb::metrics
