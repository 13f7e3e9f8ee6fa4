#include "tests/coordinator/transfer/model_fixture.h"

#include <torch/torch.h>

#include <stdexcept>

#include "common/model/config.h"
#include "common/model/denoiser.h"
#include "common/model/model_dir.h"
#include "common/motion/dataset.h"
#include "tests/test_support.h"

namespace sb::test {

void write_synth_walks(const std::filesystem::path& dir, const std::string& style, int count,
                       uint64_t seed, int frames, double fps) {
    const auto result =
        run_process({executable("synth_motion").string(), "--out", dir.string(), "--style", style,
                     "--clips", std::to_string(count), "--seed", std::to_string(seed), "--frames",
                     std::to_string(frames), "--fps", std::to_string(fps)});
    if (result.exit_code != 0) throw std::runtime_error("synth_motion failed: " + result.err);
}

void write_untrained_model(const std::filesystem::path& model_dir, const std::string& style,
                           const std::filesystem::path& data_dir, uint64_t seed,
                           const std::vector<std::string>& contact_joints) {
    motion::ClipOptions options;
    options.frames = 60;
    options.features.contact_joints = contact_joints;
    auto dataset = motion::load_clips(data_dir, options);
    if (!dataset.ok()) throw std::runtime_error(dataset.status().to_string());
    auto stats = motion::compute_standardization(dataset->clips, dataset->layout);
    if (!stats.ok()) throw std::runtime_error(stats.status().to_string());
    auto config = model::preset_config("tiny", dataset->layout.feature_dim(),
                                       dataset->layout.condition_dim());
    if (!config.ok()) throw std::runtime_error(config.status().to_string());
    torch::manual_seed(seed);
    model::Denoiser denoiser(*config);
    model::Manifest manifest;
    manifest.style = style;
    manifest.architecture = *config;
    manifest.layout = dataset->layout;
    manifest.standardization = *stats;
    manifest.training.preset = "tiny";
    manifest.training.steps = 0;  // untrained: the weights are the seeded initialisation
    manifest.training.batch = 1;
    manifest.training.seed = static_cast<int64_t>(seed);
    manifest.training.clips = static_cast<int64_t>(dataset->clips.size());
    const Status saved =
        model::save_model_dir(model_dir, manifest, model::parameter_tensors(*denoiser));
    if (!saved.ok()) throw std::runtime_error(saved.to_string());
}

std::filesystem::path add_store_model(const std::filesystem::path& store, const std::string& style,
                                      int version, const std::filesystem::path& data_dir,
                                      uint64_t seed,
                                      const std::vector<std::string>& contact_joints) {
    const auto dir = store / "models" / style / std::to_string(version);
    write_untrained_model(dir, style, data_dir, seed, contact_joints);
    return dir;
}

}  // namespace sb::test
