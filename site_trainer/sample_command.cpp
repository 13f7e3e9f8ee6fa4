// site_trainer sample: DDIM samples of a site's model written as BVH, a local sanity check of
// what the model learned. The condition (root velocity and turning) is taken from the site's
// own clips (--data), or else a straight walk at the style's mean speed, built from the
// standardization statistics in the manifest (the model directory holds no motion).
#include "site_trainer/sample_command.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <cstdio>
#include <filesystem>
#include <random>

#include "common/diffusion/bridge.h"
#include "common/diffusion/ddim.h"
#include "common/diffusion/schedule.h"
#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/commands.h"

namespace sb::site {

namespace {

// [count, T, C] standardized conditions: a straight walk at the style's mean velocity, no turn.
at::Tensor straight_walk_condition(const model::LoadedModel& model, int count) {
    const auto& s = model.standardization;
    const int64_t frames = model.manifest.architecture.frames;
    const int64_t c = model.manifest.architecture.condition_dim;
    std::vector<float> raw(static_cast<size_t>(c));
    for (int64_t i = 0; i < c; ++i)
        raw[static_cast<size_t>(i)] = s.condition_mean[static_cast<size_t>(i)];
    // Channel ranges name the turning channel; no turn means yaw rate 0 (raw units).
    if (const auto* yaw = model.layout.find_range("yaw_rate")) {
        for (int i = yaw->begin; i < yaw->end; ++i) raw[static_cast<size_t>(i)] = 0.0f;
    }
    s.standardize_condition(raw);
    return torch::tensor(raw).view({1, 1, c}).expand({count, frames, c}).contiguous();
}

// [count, T, C] standardized conditions of randomly chosen clips of the site's data.
Result<at::Tensor> data_condition(const model::LoadedModel& model, const std::string& dir,
                                  int count, uint64_t seed) {
    motion::ClipOptions options;
    options.fps = model.layout.fps;
    options.frames = static_cast<int>(model.manifest.architecture.frames);
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset, motion::load_clips(dir, options));
    std::string difference =
        motion::describe_difference(model.layout, dataset.layout, "the model", "--data " + dir);
    if (!difference.empty()) {
        return Status::invalid_argument("--data " + dir +
                                        " does not match the model: " + difference);
    }
    const int64_t frames = options.frames, c = model.manifest.architecture.condition_dim;
    at::Tensor cond = torch::empty({count, frames, c});
    std::mt19937_64 rng(seed);
    for (int i = 0; i < count; ++i) {
        std::vector<float> values = dataset.clips[rng() % dataset.clips.size()].condition;
        model.standardization.standardize_condition(values);
        std::memcpy(cond[i].data_ptr<float>(), values.data(), values.size() * sizeof(float));
    }
    return cond;
}

}  // namespace

Result<SampleReport> run_sample(const SampleOptions& config) {
    at::set_num_threads(config.threads);
    SB_ASSIGN_OR_RETURN(model::LoadedModel model, model::load_model_dir(config.model_dir));
    const auto& architecture = model.manifest.architecture;

    at::Tensor cond;
    if (config.data_dir.empty()) {
        cond = straight_walk_condition(model, config.count);
    } else {
        SB_ASSIGN_OR_RETURN(cond,
                            data_condition(model, config.data_dir, config.count, config.seed));
    }

    diffusion::CosineSchedule schedule;
    SB_ASSIGN_OR_RETURN(diffusion::DdimGrid grid,
                        diffusion::make_ddim_grid(schedule.alpha_bars(), config.steps));
    torch::manual_seed(config.seed);
    at::Tensor latent = torch::randn({config.count, architecture.frames, architecture.feature_dim});
    diffusion::CachedModelDenoiser denoiser(model.denoiser, cond, grid);
    at::Tensor samples = diffusion::ddim_decode(denoiser, latent, grid).contiguous();  // [N, T, F]

    SB_RETURN_IF_ERROR(util::ensure_directory(config.out_dir));
    SampleReport report;
    report.style = model.manifest.style;
    report.condition = config.data_dir.empty() ? "straight_walk" : "data";
    report.steps = config.steps;
    const int64_t frames = architecture.frames;
    for (int i = 0; i < config.count; ++i) {
        motion::EncodedMotion encoded;
        encoded.frames = static_cast<int>(frames);
        const float* x = samples[i].data_ptr<float>();
        encoded.features.assign(x, x + frames * architecture.feature_dim);
        at::Tensor c_i = cond[i].contiguous();
        encoded.condition.assign(c_i.data_ptr<float>(),
                                 c_i.data_ptr<float>() + frames * architecture.condition_dim);
        model.standardization.unstandardize_features(encoded.features);
        model.standardization.unstandardize_condition(encoded.condition);
        SB_ASSIGN_OR_RETURN(motion::Motion motion, motion::decode_motion(model.layout, encoded));
        char name[64];
        std::snprintf(name, sizeof(name), "%s_sample_%03d.bvh", model.manifest.style.c_str(), i);
        std::filesystem::path path = std::filesystem::path(config.out_dir) / name;
        SB_RETURN_IF_ERROR(motion::write_bvh(path, motion).with_prefix(path.string()));
        report.files.push_back(path.string());
    }
    return report;
}

void print(const SampleReport& report, bool json, std::ostream& out) {
    if (json) {
        json::Object o;
        o["style"] = report.style;
        o["condition"] = report.condition;
        o["steps"] = report.steps;
        json::Array files;
        for (const std::string& path : report.files) files.emplace_back(path);
        o["files"] = std::move(files);
        out << json::dump(o) << "\n";
        return;
    }
    for (const std::string& path : report.files) out << path << "\n";
}

int sample_command(const std::vector<std::string>& args) {
    SampleOptions config;
    bool json = false;
    cli::Command command(
        "site_trainer sample --model MODEL_DIR --out DIR [--count N] [--seed S] [--data DIR]",
        "Generates motions in the model's style with DDIM (eta = 0) and writes them as BVH "
        "(<style>_sample_<i>.bvh) on the model's reference skeleton. The root path follows a "
        "straight walk at the style's mean speed, or the path of random clips of --data.");
    command
        .add_string("--model", "MODEL_DIR", "model directory written by train", &config.model_dir,
                    true)
        .add_string("--out", "DIR", "directory for the BVH files (created if missing)",
                    &config.out_dir, true)
        .add_int("--count", "N", "motions to generate (default 4)", &config.count, 1, 1000)
        .add_int("--seed", "S", "seed of the noise and of the clip choice (default 0)",
                 &config.seed, uint64_t{0}, uint64_t{1} << 53)
        .add_int("--steps", "S", "DDIM steps (default 50)", &config.steps, 1, 1000)
        .add_string("--data", "DIR", "take conditions from clips of these BVH files",
                    &config.data_dir)
        .add_int("--threads", "T", "LibTorch threads (default 1)", &config.threads, 1, 64)
        .add_flag("--json", "print the written files as JSON", &json);
    return cli::run(
        "site_trainer", command, args, [] { return Status{}; },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(SampleReport report, run_sample(config));
            print(report, json);
            return {};
        });
}

}  // namespace sb::site
