#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/privacy/rdp.h"
#include "common/util/status.h"

// Standardization statistics under differential privacy, for DP training: the per-channel mean
// and standard deviation a DP bundle publishes are released by two Gaussian mechanisms on the
// same privacy units as DP-SGD, and their cost is composed into the same RDP accountant.
//
// Channels (the F features then the C condition values) are first put on a public scale that
// depends only on the channel's unit in the layout, never on the data:
//   z = (x - center) / scale, with (center, scale) = "m" (root height) (1, 1); "6d" the identity
//   rotation's 6D (1, 0, 0, 0, 1, 0) and 1; "flag" (0.5, 0.5); "m/s" (0, 2); "rad/s" (0, pi).
// Per unit u (a file or a clip: the training's --dp-unit), over the frames of its clips:
//   release 1: a_u = mean z, clipped to L2 norm mean_clip;
//              mean_z = (sum_u a_u + N(0, (sigma mean_clip)^2 I)) / n
//   release 2: d_u = mean (z - mean_z)^2, clipped to L2 norm spread_clip;
//              var_z = (sum_u d_u + N(0, (sigma spread_clip)^2 I)) / n, floored at
//              floor_z = (sigma spread_clip / n) (one noise standard deviation)
//   mean = center + scale mean_z, std = max(scale sqrt(var_z), min_std).
// Each release is one Gaussian mechanism of sensitivity 1 (in clip norms) under adding or
// removing a unit: RDP alpha / (2 sigma^2) each, i.e. the accountant's phase (q = 1, sigma,
// 2 steps). The number of units n is treated as public, as DP-SGD's sample rate q = batch / n
// already states it. var_z is the spread about the released mean, so it includes the mean's
// own error: standardized channels stay of order one however noisy the mean is.
//
// Every unit weighs the same (not every frame, as compute_standardization does).
// The noise comes from a seeded std::mt19937_64: the seed must be secret (see
// load_or_create_noise_seed), since whoever knows it can subtract the noise.
namespace sb::site {

struct DpStatisticsOptions {
    double noise_multiplier = 4.0;            // sigma of each release: noise std over its clip
    double mean_clip = 2.0;                   // L2 bound of a unit's mean vector a_u (scaled)
    double spread_clip = 0.5;                 // L2 bound of a unit's spread vector d_u (scaled)
    double min_std = motion::kDefaultMinStd;  // floor of every std, raw units

    Status validate() const;
};

// The accountant's phases of the two releases: {q = 1, sigma, 2 steps}.
std::vector<privacy::AccountedPhase> statistics_phases(const DpStatisticsOptions& options);

// The public (center, scale) of each of the F + C channels, from the layout's channel units.
// InvalidArgument for a unit without a public scale.
struct PublicScale {
    std::vector<double> center;  // [F + C]
    std::vector<double> scale;   // [F + C], > 0
};
Result<PublicScale> public_scale(const motion::FeatureLayout& layout);

struct DpStatistics {
    motion::Standardization standardization;
    int64_t units = 0;           // n
    int64_t mean_clipped = 0;    // units whose a_u was clipped (a count, for the site's log)
    int64_t spread_clipped = 0;  // units whose d_u was clipped
};

// clips: the raw clips (features [T * F], condition [T * C]); clip_units[i]: the unit of clip i
// (any integer id; clips with the same id form one unit). noise_seed: secret.
Result<DpStatistics> dp_standardization(const std::vector<motion::Clip>& clips,
                                        const std::vector<int64_t>& clip_units,
                                        const motion::FeatureLayout& layout,
                                        const DpStatisticsOptions& options, uint64_t noise_seed);

// The secret seed of a DP run's noise, kept next to its checkpoint and never published:
// MODEL_DIR/dp-noise.seed (mode 0600), created from std::random_device on the first run and read
// back by --resume, so a resumed run draws the same statistics.
constexpr const char* kNoiseSeedFileName = "dp-noise.seed";
Result<uint64_t> load_or_create_noise_seed(const std::filesystem::path& model_dir);

}  // namespace sb::site
