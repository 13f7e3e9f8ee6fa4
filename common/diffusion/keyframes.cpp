#include "common/diffusion/keyframes.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numeric>
#include <stdexcept>
#include <string>

namespace sb::diffusion {

int keyframe_count(size_t frames, const KeyframeOptions& options) {
    if (frames == 0) return 0;
    const int gap = std::max(options.min_gap, 1);
    const long wanted = std::lround(static_cast<double>(frames) * options.per_150_frames / 150.0);
    const long fit = static_cast<long>((frames - 1) / static_cast<size_t>(gap)) + 1;
    return static_cast<int>(std::clamp(wanted, 1L, fit));
}

std::vector<double> summed_joint_acceleration(std::span<const double> positions, size_t frames,
                                              size_t joints, double fps) {
    if (positions.size() != frames * joints * 3) {
        throw std::invalid_argument("summed_joint_acceleration: expected " +
                                    std::to_string(frames) + " x " + std::to_string(joints) +
                                    " x 3 positions, got " + std::to_string(positions.size()));
    }
    std::vector<double> saliency(frames, 0.0);
    for (size_t t = 1; t + 1 < frames; ++t) {
        double sum = 0.0;
        for (size_t j = 0; j < joints; ++j) {
            double sq = 0.0;
            for (size_t a = 0; a < 3; ++a) {
                const double d = positions[((t + 1) * joints + j) * 3 + a] -
                                 2.0 * positions[(t * joints + j) * 3 + a] +
                                 positions[((t - 1) * joints + j) * 3 + a];
                sq += d * d;
            }
            sum += std::sqrt(sq);
        }
        saliency[t] = sum * fps * fps;
    }
    return saliency;
}

std::vector<int> select_keyframes(std::span<const double> saliency,
                                  const KeyframeOptions& options) {
    const int frames = static_cast<int>(saliency.size());
    const int count = keyframe_count(saliency.size(), options);
    const int gap = std::max(options.min_gap, 1);
    std::vector<int> chosen;
    auto keeps_gap = [&](int t) {
        return std::all_of(chosen.begin(), chosen.end(),
                           [&](int c) { return std::abs(c - t) >= gap; });
    };

    std::vector<int> candidates;
    for (int t = 1; t + 1 < frames; ++t) {
        if (saliency[t] > saliency[t - 1] && saliency[t] >= saliency[t + 1])
            candidates.push_back(t);
    }
    std::stable_sort(candidates.begin(), candidates.end(),
                     [&](int a, int b) { return saliency[a] > saliency[b]; });
    for (int t : candidates) {
        if (static_cast<int>(chosen.size()) == count) break;
        if (keeps_gap(t)) chosen.push_back(t);
    }

    // Block fallback: a motion with few accelerations peaks (a still pose, a constant glide).
    for (int block = 0; block < count && static_cast<int>(chosen.size()) < count; ++block) {
        const int begin = block * frames / count;
        const int end = (block + 1) * frames / count;
        const bool has_keyframe =
            std::any_of(chosen.begin(), chosen.end(), [&](int c) { return c >= begin && c < end; });
        if (has_keyframe) continue;
        const double centre = 0.5 * (begin + end - 1);
        int best = -1;
        for (int t = begin; t < end; ++t) {
            if (!keeps_gap(t)) continue;
            if (best < 0 || saliency[t] > saliency[best] ||
                (saliency[t] == saliency[best] && std::abs(t - centre) < std::abs(best - centre))) {
                best = t;
            }
        }
        if (best >= 0) chosen.push_back(best);
    }
    std::sort(chosen.begin(), chosen.end());
    return chosen;
}

}  // namespace sb::diffusion
