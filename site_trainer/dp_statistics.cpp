#include "site_trainer/dp_statistics.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <string>

#include "common/util/fs.h"

namespace sb::site {

namespace {

// Scales a vector down to L2 norm `clip` when it is longer; true when it was.
bool clip_to(std::vector<double>& v, double clip) {
    double squared = 0;
    for (double x : v) squared += x * x;
    const double norm = std::sqrt(squared);
    if (norm <= clip) return false;
    for (double& x : v) x *= clip / norm;
    return true;
}

}  // namespace

Status DpStatisticsOptions::validate() const {
    if (!(noise_multiplier > 0 && noise_multiplier <= 1e4))
        return Status::invalid_argument("--dp-stats-noise must be in (0, 1e4]");
    if (!(mean_clip > 0 && mean_clip <= 1e3) || !(spread_clip > 0 && spread_clip <= 1e3))
        return Status::invalid_argument("DP statistics clip norms must be in (0, 1e3]");
    if (!(min_std > 0)) return Status::invalid_argument("DP statistics: min_std must be positive");
    return {};
}

std::vector<privacy::AccountedPhase> statistics_phases(const DpStatisticsOptions& options) {
    return {{/*sample_rate=*/1.0, options.noise_multiplier, /*steps=*/2}};
}

Result<PublicScale> public_scale(const motion::FeatureLayout& layout) {
    PublicScale s;
    auto add = [&](const std::vector<motion::ChannelRange>& ranges, int dim) -> Status {
        const size_t first = s.center.size();
        s.center.resize(first + static_cast<size_t>(dim), 0.0);
        s.scale.resize(first + static_cast<size_t>(dim), 0.0);
        for (const motion::ChannelRange& r : ranges) {
            for (int c = r.begin; c < r.end; ++c) {
                const size_t k = first + static_cast<size_t>(c);
                if (r.unit == "m") {
                    s.center[k] = 1.0, s.scale[k] = 1.0;
                } else if (r.unit == "6d") {
                    const int within = (c - r.begin) % 6;  // {R00, R01, R02, R10, R11, R12}
                    s.center[k] = within == 0 || within == 4 ? 1.0 : 0.0, s.scale[k] = 1.0;
                } else if (r.unit == "flag") {
                    s.center[k] = 0.5, s.scale[k] = 0.5;
                } else if (r.unit == "m/s") {
                    s.center[k] = 0.0, s.scale[k] = 2.0;
                } else if (r.unit == "rad/s") {
                    s.center[k] = 0.0, s.scale[k] = M_PI;
                } else {
                    return Status::invalid_argument(
                        "DP statistics: channel range '" + r.name + "' has unit '" + r.unit +
                        "', which has no public scale (known: m, 6d, flag, m/s, rad/s)");
                }
            }
        }
        for (size_t k = first; k < s.scale.size(); ++k) {
            if (!(s.scale[k] > 0)) {
                return Status::invalid_argument("DP statistics: channel " + std::to_string(k) +
                                                " is in no channel range of the layout");
            }
        }
        return {};
    };
    SB_RETURN_IF_ERROR(add(layout.features, layout.feature_dim()));
    SB_RETURN_IF_ERROR(add(layout.condition, layout.condition_dim()));
    return s;
}

Result<DpStatistics> dp_standardization(const std::vector<motion::Clip>& clips,
                                        const std::vector<int64_t>& clip_units,
                                        const motion::FeatureLayout& layout,
                                        const DpStatisticsOptions& options, uint64_t noise_seed) {
    SB_RETURN_IF_ERROR(options.validate());
    if (clips.empty()) return Status::invalid_argument("DP statistics: no clips");
    if (clip_units.size() != clips.size()) {
        return Status::invalid_argument("DP statistics: " + std::to_string(clip_units.size()) +
                                        " unit ids for " + std::to_string(clips.size()) + " clips");
    }
    SB_ASSIGN_OR_RETURN(PublicScale scale, public_scale(layout));
    const size_t f = static_cast<size_t>(layout.feature_dim());
    const size_t c = static_cast<size_t>(layout.condition_dim());
    const size_t d = f + c;
    std::map<int64_t, std::vector<const motion::Clip*>> units;
    for (size_t i = 0; i < clips.size(); ++i) {
        const motion::Clip& clip = clips[i];
        if (clip.features.size() % f != 0 ||
            clip.condition.size() / c != clip.features.size() / f) {
            return Status::invalid_argument("DP statistics: clip from " + clip.file +
                                            " does not fit the layout (F = " + std::to_string(f) +
                                            ", C = " + std::to_string(c) + ")");
        }
        units[clip_units[i]].push_back(&clip);
    }
    const double n = static_cast<double>(units.size());

    // The unit's mean over its frames of g(z) per channel, g applied to the scaled value z.
    auto unit_mean = [&](const std::vector<const motion::Clip*>& members, auto g) {
        std::vector<double> sum(d, 0.0);
        size_t frames = 0;
        for (const motion::Clip* clip : members) {
            const size_t t_count = clip->features.size() / f;
            for (size_t t = 0; t < t_count; ++t) {
                for (size_t k = 0; k < d; ++k) {
                    const double x =
                        k < f ? clip->features[t * f + k] : clip->condition[t * c + (k - f)];
                    sum[k] += g(k, (x - scale.center[k]) / scale.scale[k]);
                }
            }
            frames += t_count;
        }
        for (double& v : sum) v /= static_cast<double>(std::max<size_t>(frames, 1));
        return sum;
    };

    std::mt19937_64 rng(noise_seed);
    std::normal_distribution<double> gaussian(0.0, 1.0);
    DpStatistics out;
    out.units = static_cast<int64_t>(units.size());
    // A Gaussian release of the clipped per-unit vectors' sum, divided by n.
    auto release = [&](auto g, double clip, int64_t& clipped) {
        std::vector<double> total(d, 0.0);
        for (const auto& [unit, members] : units) {
            std::vector<double> v = unit_mean(members, g);
            clipped += clip_to(v, clip);
            for (size_t k = 0; k < d; ++k) total[k] += v[k];
        }
        for (double& v : total) v = (v + options.noise_multiplier * clip * gaussian(rng)) / n;
        return total;
    };
    const std::vector<double> mean_z =
        release([](size_t, double z) { return z; }, options.mean_clip, out.mean_clipped);
    const std::vector<double> var_z =
        release([&](size_t k, double z) { return (z - mean_z[k]) * (z - mean_z[k]); },
                options.spread_clip, out.spread_clipped);

    const double floor_z = options.noise_multiplier * options.spread_clip / n;
    motion::Standardization& s = out.standardization;
    for (size_t k = 0; k < d; ++k) {
        const double mean = scale.center[k] + scale.scale[k] * mean_z[k];
        const double sd =
            std::max(scale.scale[k] * std::sqrt(std::max(var_z[k], floor_z)), options.min_std);
        (k < f ? s.feature_mean : s.condition_mean).push_back(static_cast<float>(mean));
        (k < f ? s.feature_std : s.condition_std).push_back(static_cast<float>(sd));
    }
    return out;
}

Result<uint64_t> load_or_create_noise_seed(const std::filesystem::path& model_dir) {
    const std::filesystem::path path = model_dir / kNoiseSeedFileName;
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) {
        SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, 64));
        try {
            size_t used = 0;
            const uint64_t seed = std::stoull(text, &used);
            if (used == text.size() || text.substr(used) == "\n") return seed;
        } catch (const std::exception&) {
        }
        return Status::corrupt(path.string() +
                               ": not a noise seed (one decimal integer); delete the model "
                               "directory and train again");
    }
    std::random_device device;
    const uint64_t seed = (static_cast<uint64_t>(device()) << 32) ^ device();
    SB_RETURN_IF_ERROR(util::ensure_directory(model_dir));
    SB_RETURN_IF_ERROR(
        util::write_file_atomic(path, std::to_string(seed) + "\n", util::FileAccess::kOwnerOnly));
    return seed;
}

}  // namespace sb::site
