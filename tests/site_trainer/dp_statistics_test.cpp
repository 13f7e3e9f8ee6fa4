// The standardization statistics under DP (site_trainer/dp_statistics.h): the release is within
// its noise of the exact per-unit statistics, its cost is in the accountant's epsilon, and a
// non-DP training is what it was.
#include "site_trainer/dp_statistics.h"

#include <sys/stat.h>
#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>

#include "common/model/model_dir.h"
#include "common/util/fs.h"
#include "site_trainer/trainer.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

void synthesize(const TempDir& dir, const std::string& style, int files) {
    auto result = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                         (dir / "data").string(), "--style", style, "--clips",
                                         std::to_string(files), "--seed", "5", "--frames", "150"});
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
}

sb::motion::Dataset raw_clips(const TempDir& dir) {
    sb::motion::ClipOptions options;
    options.frames = 60;
    options.stride = 8;
    auto dataset = sb::motion::load_clips(dir / "data", options);
    REQUIRE(dataset.ok());
    return std::move(*dataset);
}

// Per channel of the F + C: the mean over units (each clip one unit) of the unit's mean of g(z),
// z the publicly scaled value.
template <typename G>
std::vector<double> unit_weighted(const sb::motion::Dataset& data, const sb::site::PublicScale& s,
                                  G g) {
    const size_t f = static_cast<size_t>(data.layout.feature_dim());
    const size_t c = static_cast<size_t>(data.layout.condition_dim());
    std::vector<double> total(f + c, 0.0);
    for (const sb::motion::Clip& clip : data.clips) {
        const size_t frames = clip.features.size() / f;
        for (size_t k = 0; k < f + c; ++k) {
            double sum = 0;
            for (size_t t = 0; t < frames; ++t) {
                const double x = k < f ? clip.features[t * f + k] : clip.condition[t * c + k - f];
                sum += g(k, (x - s.center[k]) / s.scale[k]);
            }
            total[k] += sum / static_cast<double>(frames);
        }
    }
    for (double& v : total) v /= static_cast<double>(data.clips.size());
    return total;
}

// Errors in units of their expected standard deviation: ~N(0, 1) each.
void check_standard_normal(const std::vector<double>& errors) {
    REQUIRE(errors.size() >= 40);
    double squared = 0, largest = 0;
    for (double e : errors) {
        squared += e * e;
        largest = std::max(largest, std::abs(e));
    }
    const double rms = std::sqrt(squared / static_cast<double>(errors.size()));
    INFO("channels " << errors.size() << ", rms " << rms << ", max " << largest);
    // The RMS of n standard normals has standard deviation ~1 / sqrt(2n) (< 0.06 here).
    CHECK(rms > 0.75);
    CHECK(rms < 1.25);
    CHECK(largest < 4.5);
}

}  // namespace

TEST_CASE(
    "dp statistics: the released means and stds are within the expected noise of the "
    "true ones",
    "[site][dp]") {
    TempDir dir;
    synthesize(dir, "sneaky", 3);
    const sb::motion::Dataset data = raw_clips(dir);
    const size_t n = data.clips.size();
    REQUIRE(n >= 30);
    std::vector<int64_t> units(n);
    std::iota(units.begin(), units.end(), int64_t{0});
    auto scale = sb::site::public_scale(data.layout);
    REQUIRE(scale.ok());

    sb::site::DpStatisticsOptions options;
    // No unit is clipped (checked below), so each error is the noise alone. The synthetic
    // clips' spreads on the public scale are 1e-5 .. 3e-2, so the spread's noise
    // (sigma spread_clip / n, ~6e-5 here) must be small for most channels to rise above it.
    options.noise_multiplier = 5e-5;
    options.mean_clip = 40;
    options.spread_clip = 40;
    auto released = sb::site::dp_standardization(data.clips, units, data.layout, options, 77);
    REQUIRE(released.ok());
    CHECK(released->units == static_cast<int64_t>(n));
    CHECK(released->mean_clipped == 0);
    CHECK(released->spread_clipped == 0);
    const sb::motion::Standardization& s = released->standardization;
    const size_t f = s.feature_mean.size();
    auto mean_of = [&](size_t k) { return k < f ? s.feature_mean[k] : s.condition_mean[k - f]; };
    auto std_of = [&](size_t k) { return k < f ? s.feature_std[k] : s.condition_std[k - f]; };
    const size_t d = f + s.condition_mean.size();

    // Means: mean_z = exact + N(0, (sigma mean_clip / n)^2) per channel.
    const std::vector<double> exact_mean =
        unit_weighted(data, *scale, [](size_t, double z) { return z; });
    const double mean_noise = options.noise_multiplier * options.mean_clip / static_cast<double>(n);
    std::vector<double> mean_errors, released_z(d);
    for (size_t k = 0; k < d; ++k) {
        released_z[k] = (mean_of(k) - scale->center[k]) / scale->scale[k];
        mean_errors.push_back((released_z[k] - exact_mean[k]) / mean_noise);
    }
    check_standard_normal(mean_errors);

    // Spreads about the released mean: var_z = exact + N(0, (sigma spread_clip / n)^2). The
    // channels are chosen by their exact spread, never by the released one: keeping only
    // releases above the noise floor would keep the channels whose noise came out positive,
    // and their errors would not be N(0, 1). Where the exact spread is 5 noise stds above the
    // floor, neither the floor (P ~ 3e-7 per channel) nor min_std decides the std.
    const std::vector<double> exact_spread = unit_weighted(data, *scale, [&](size_t k, double z) {
        return (z - released_z[k]) * (z - released_z[k]);
    });
    const double spread_noise =
        options.noise_multiplier * options.spread_clip / static_cast<double>(n);
    std::vector<double> spread_errors;
    for (size_t k = 0; k < d; ++k) {
        if (exact_spread[k] < 6 * spread_noise) continue;
        const double var_z = std::pow(std_of(k) / scale->scale[k], 2.0);
        CHECK(var_z > spread_noise);
        CHECK(std_of(k) > options.min_std);
        spread_errors.push_back((var_z - exact_spread[k]) / spread_noise);
    }
    check_standard_normal(spread_errors);

    // The noise is the seed's: the same seed gives the same release, another seed another.
    auto again = sb::site::dp_standardization(data.clips, units, data.layout, options, 77);
    auto other = sb::site::dp_standardization(data.clips, units, data.layout, options, 78);
    REQUIRE(again.ok());
    REQUIRE(other.ok());
    CHECK(again->standardization == s);
    CHECK_FALSE(other->standardization == s);

    // Clipping engages with a small clip norm, and every std stays positive and finite.
    options.mean_clip = 0.05;
    options.spread_clip = 0.001;
    auto clipped = sb::site::dp_standardization(data.clips, units, data.layout, options, 77);
    REQUIRE(clipped.ok());
    CHECK(clipped->mean_clipped == static_cast<int64_t>(n));
    CHECK(clipped->spread_clipped > 0);
    for (float v : clipped->standardization.feature_std) CHECK((std::isfinite(v) && v > 0));
}

TEST_CASE("dp statistics: their cost is in the accountant, so epsilon with them is larger",
          "[site][dp]") {
    TempDir dir;
    synthesize(dir, "proud", 2);
    sb::site::DpStatisticsRequest request;
    request.unit_is_file = false;
    request.noise_seed = 99;
    auto set = sb::site::load_training_set(dir / "data", 60, 8, &request);
    REQUIRE(set.ok());
    REQUIRE(set->dp_statistics.has_value());
    auto config =
        sb::model::preset_config("tiny", set->layout.feature_dim(), set->layout.condition_dim());
    REQUIRE(config.ok());

    sb::site::TrainerOptions options;
    options.batch = 4;
    options.seed = 11;
    options.dp.enabled = true;
    options.dp.noise_multiplier = 1.1;
    options.dp.unit_is_file = false;
    sb::site::TrainerOptions with_statistics = options;
    with_statistics.dp.prior = sb::site::statistics_phases(request.options);
    with_statistics.dp.noise_seed = request.noise_seed;

    // One run after the other: a Trainer seeds LibTorch's default generator when it is built
    // and draws its diffusion times and noises from it, so runs stepped in turn would take each
    // other's draws and none would be an uninterrupted run.
    sb::site::Trainer plain_dp(*config, options, set->features, set->condition, set->clip_files);
    for (int i = 0; i < 6; ++i) plain_dp.step();
    sb::site::Trainer straight(*config, with_statistics, set->features, set->condition,
                               set->clip_files);
    for (int i = 0; i < 6; ++i) straight.step();
    const double q = straight.sample_rate();
    CHECK(plain_dp.privacy_spent().epsilon ==
          Approx(sb::privacy::epsilon_for(q, 1.1, 6, options.dp.delta)));
    CHECK(straight.privacy_spent().epsilon ==
          Approx(sb::privacy::epsilon_for({{q, 1.1, 6}, {1.0, request.options.noise_multiplier, 2}},
                                          options.dp.delta)));
    CHECK(straight.privacy_spent().epsilon > plain_dp.privacy_spent().epsilon);

    // For a target epsilon, the statistics leave less budget: the steps need more noise.
    auto sigma_alone = sb::privacy::noise_multiplier_for(8, 1e-5, q, 500);
    auto sigma_after =
        sb::privacy::noise_multiplier_for(8, 1e-5, q, 500, 1000.0, with_statistics.dp.prior);
    REQUIRE(sigma_alone.ok());
    REQUIRE(sigma_after.ok());
    CHECK(*sigma_after > *sigma_alone);

    // Resume keeps the statistics' phase and the secret noise generator: the same run.
    {
        sb::site::Trainer first(*config, with_statistics, set->features, set->condition,
                                set->clip_files);
        for (int i = 0; i < 3; ++i) first.step();
        REQUIRE(sb::site::write_checkpoint(dir / "ckpt.safetensors", first).ok());
    }
    sb::site::Trainer resumed(*config, with_statistics, set->features, set->condition,
                              set->clip_files);
    REQUIRE(sb::site::read_checkpoint(dir / "ckpt.safetensors", resumed).ok());
    for (int i = 0; i < 3; ++i) resumed.step();
    CHECK(resumed.checkpoint_state() == straight.checkpoint_state());
    const auto a = resumed.checkpoint_tensors(), b = straight.checkpoint_tensors();
    REQUIRE(a.size() == b.size());
    CHECK(a.count("rng.dp_noise") == 0);
    for (const auto& [name, tensor] : a) {
        INFO(name);
        CHECK(torch::equal(tensor, b.at(name)));
    }
    // The DP noise is not the public seed's: the same --seed with the secret differs.
    const auto public_noise = plain_dp.ema_weights(), secret_noise = straight.ema_weights();
    bool differs = false;
    for (const auto& [name, tensor] : public_noise)
        differs |= !torch::equal(tensor, secret_noise.at(name));
    CHECK(differs);
}

TEST_CASE("dp: with a secret noise seed the Poisson sample is the secret's, not --seed's",
          "[site][dp]") {
    TempDir dir;
    synthesize(dir, "happy", 2);
    auto set = sb::site::load_training_set(dir / "data", 60, 8);
    REQUIRE(set.ok());
    auto config =
        sb::model::preset_config("tiny", set->layout.feature_dim(), set->layout.condition_dim());
    REQUIRE(config.ok());
    sb::site::TrainerOptions options;
    options.batch = 4;
    options.seed = 11;
    options.dp.enabled = true;
    options.dp.noise_multiplier = 1.1;
    options.dp.unit_is_file = false;
    // The first step's loss is taken before any noise is added: with the same --seed (the same
    // initialization and diffusion draws) it tells which units the step sampled.
    auto first_loss = [&](std::optional<uint64_t> secret) {
        sb::site::TrainerOptions o = options;
        o.dp.noise_seed = secret;
        sb::site::Trainer trainer(*config, o, set->features, set->condition, set->clip_files);
        return trainer.step().total;
    };
    const double public_sample = first_loss(std::nullopt);
    const double secret_a = first_loss(1), secret_a_again = first_loss(1), secret_b = first_loss(2);
    CHECK(secret_a == secret_a_again);
    CHECK(secret_a != public_sample);
    CHECK(secret_a != secret_b);
    CHECK(public_sample == first_loss(std::nullopt));
}

TEST_CASE("dp statistics: train releases them under DP, and a non-DP train is unchanged",
          "[site][dp]") {
    TempDir dir;
    synthesize(dir, "tired", 3);
    const std::string site_trainer = sb::test::executable("site_trainer").string();
    auto train = [&](const std::string& out, std::vector<std::string> extra) {
        std::vector<std::string> argv = {site_trainer, "train",
                                         "--data",     (dir / "data").string(),
                                         "--style",    "tired",
                                         "--preset",   "tiny",
                                         "--steps",    "4",
                                         "--batch",    "4",
                                         "--out",      (dir / out).string()};
        argv.insert(argv.end(), extra.begin(), extra.end());
        auto result = sb::test::run_process(argv);
        INFO(result.err);
        REQUIRE(result.exit_code == 0);
        auto model = sb::model::load_model_dir(dir / out);
        REQUIRE(model.ok());
        return std::move(*model);
    };
    auto bytes = [&](const std::string& path) {
        auto text = sb::util::read_file(dir / path, 1 << 26);
        REQUIRE(text.ok());
        return *text;
    };

    // Without DP: the exact statistics of every frame, no record, no seed file, and the same
    // bytes every time.
    const auto plain = train("plain", {});
    const auto again = train("plain-again", {});
    sb::motion::ClipOptions clip_options;
    clip_options.frames = 60;
    auto clips = sb::motion::load_clips(dir / "data", clip_options);
    REQUIRE(clips.ok());
    auto exact = sb::motion::compute_standardization(clips->clips, clips->layout);
    REQUIRE(exact.ok());
    CHECK(plain.manifest.standardization == *exact);
    CHECK_FALSE(plain.manifest.privacy.has_value());
    CHECK_FALSE(std::filesystem::exists(dir / "plain" / sb::site::kNoiseSeedFileName));
    CHECK(bytes("plain/weights.safetensors") == bytes("plain-again/weights.safetensors"));
    CHECK(bytes("plain/manifest.json") == bytes("plain-again/manifest.json"));

    // With DP: released statistics, recorded, paid for in epsilon; the seed stays at the site.
    const auto dp =
        train("dp", {"--dp-noise", "1.1", "--dp-unit", "clip", "--dp-stats-noise", "3"});
    REQUIRE(dp.manifest.privacy.has_value());
    const auto& record = *dp.manifest.privacy;
    REQUIRE(record.statistics.has_value());
    CHECK(record.statistics->noise_multiplier == 3);
    CHECK(record.statistics->releases == 2);
    const double steps_only =
        sb::privacy::epsilon_for(record.sample_rate, 1.1, record.steps, record.delta);
    CHECK(record.epsilon == Approx(sb::privacy::epsilon_for(
                                {{record.sample_rate, 1.1, 4}, {1.0, 3.0, 2}}, record.delta)));
    CHECK(record.epsilon > steps_only);
    CHECK_FALSE(dp.manifest.standardization == *exact);
    const auto seed_file = dir / "dp" / sb::site::kNoiseSeedFileName;
    REQUIRE(std::filesystem::exists(seed_file));
    struct stat info {};
    REQUIRE(::stat(seed_file.c_str(), &info) == 0);
    CHECK((info.st_mode & 0777) == 0600);
    // The noise is not a function of --seed: another run with the same options differs.
    const auto dp_again =
        train("dp-again", {"--dp-noise", "1.1", "--dp-unit", "clip", "--dp-stats-noise", "3"});
    CHECK_FALSE(dp_again.manifest.standardization == dp.manifest.standardization);
    CHECK(bytes("dp/weights.safetensors") != bytes("dp-again/weights.safetensors"));
}

TEST_CASE("dp: a checkpoint and the seed file are the owner's, the checkpoint holds no seed",
          "[site][dp][files]") {
    TempDir dir;
    synthesize(dir, "tired", 2);
    auto set = sb::site::load_training_set(dir / "data", 60, 8);
    REQUIRE(set.ok());
    auto config =
        sb::model::preset_config("tiny", set->layout.feature_dim(), set->layout.condition_dim());
    REQUIRE(config.ok());
    const mode_t old_mask = ::umask(022);
    const auto seed = sb::site::load_or_create_noise_seed(dir.path());
    REQUIRE(seed.ok());
    sb::site::TrainerOptions options;
    options.batch = 4;
    options.seed = 11;
    options.dp.enabled = true;
    options.dp.noise_multiplier = 1.1;
    options.dp.unit_is_file = false;
    options.dp.noise_seed = *seed;

    sb::site::Trainer straight(*config, options, set->features, set->condition, set->clip_files);
    for (int i = 0; i < 4; ++i) straight.step();
    {
        sb::site::Trainer first(*config, options, set->features, set->condition, set->clip_files);
        for (int i = 0; i < 2; ++i) first.step();
        REQUIRE(sb::site::write_checkpoint(dir / "checkpoint.safetensors", first).ok());
    }
    ::umask(old_mask);
    // Neither file is readable by anyone but its owner under umask 022.
    for (const char* name : {"checkpoint.safetensors", sb::site::kNoiseSeedFileName}) {
        INFO(name);
        struct stat st {};
        REQUIRE(::stat((dir / name).c_str(), &st) == 0);
        CHECK((st.st_mode & 0777) == 0600);
    }
    // The secret is in no byte order, neither as is nor as the old generator state held it (the
    // seed xor 0x5DEECE66D, first in a CPU generator's state).
    auto bytes = sb::util::read_file(dir / "checkpoint.safetensors", 1u << 30);
    REQUIRE(bytes.ok());
    for (const uint64_t value : {*seed, *seed ^ uint64_t{0x5DEECE66D}}) {
        std::string little(8, '\0'), big(8, '\0');
        for (size_t i = 0; i < 8; ++i) {
            little[i] = static_cast<char>(value >> (8 * i));
            big[7 - i] = little[i];
        }
        CHECK(bytes->find(little) == std::string::npos);
        CHECK(bytes->find(big) == std::string::npos);
    }
    // And a resume still continues bit for bit: the noise comes back from the seed file.
    sb::site::Trainer resumed(*config, options, set->features, set->condition, set->clip_files);
    REQUIRE(sb::site::read_checkpoint(dir / "checkpoint.safetensors", resumed).ok());
    for (int i = 0; i < 2; ++i) resumed.step();
    CHECK(resumed.checkpoint_state() == straight.checkpoint_state());
    const auto a = resumed.checkpoint_tensors(), b = straight.checkpoint_tensors();
    REQUIRE(a.size() == b.size());
    for (const auto& [name, tensor] : a) {
        INFO(name);
        CHECK(torch::equal(tensor, b.at(name)));
    }
}
