#include "tests/coordinator/federation/walk_models.h"

#include <torch/torch.h>

#include <stdexcept>

#include "common/model/denoiser.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "tests/common/diffusion/bridge_fixture.h"
#include "tests/common/model/model_fixtures.h"

namespace sb::test {

namespace {

template <typename T>
T value_or_throw(Result<T> result) {
    if (!result.ok()) throw std::runtime_error(result.status().to_string());
    return std::move(*result);
}

}  // namespace

model::Manifest write_walk_model(const std::filesystem::path& dir, const std::string& style,
                                 uint64_t seed, const std::string& preset) {
    model::Manifest manifest = legged_manifest(preset);
    manifest.style = style;
    manifest.training.seed = static_cast<int64_t>(seed);
    std::vector<motion::Clip> clips;
    for (int k = 0; k < 3; ++k) {
        const int frames = static_cast<int>(manifest.architecture.frames) + 60;
        motion::Motion walk =
            procedural_walk(legged_skeleton(), frames, 30.0, 1.0 + 0.2 * k, 0.1 * k, k);
        auto encoded = value_or_throw(motion::encode_motion(manifest.layout, walk));
        motion::ClipOptions options;
        options.frames = static_cast<int>(manifest.architecture.frames);
        auto sliced = motion::slice_clips(encoded, manifest.layout, options, "walk");
        clips.insert(clips.end(), sliced.begin(), sliced.end());
    }
    manifest.standardization =
        value_or_throw(motion::compute_standardization(clips, manifest.layout));
    torch::manual_seed(seed);
    model::Denoiser denoiser(manifest.architecture);
    Status saved = model::save_model_dir(dir, manifest, model::parameter_tensors(*denoiser));
    if (!saved.ok()) throw std::runtime_error(saved.to_string());
    return manifest;
}

std::string walk_bvh(int frames, double phase) {
    return value_or_throw(
        motion::format_bvh(procedural_walk(legged_skeleton(), frames, 30.0, 1.1, 0.2, phase)));
}

}  // namespace sb::test
