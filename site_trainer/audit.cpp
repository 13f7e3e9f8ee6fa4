#include "site_trainer/audit.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <set>
#include <string_view>
#include <unordered_map>

#include "common/diffusion/bridge.h"
#include "common/diffusion/ddim.h"
#include "common/diffusion/schedule.h"
#include "common/metrics/motion_metrics.h"
#include "common/model/model_dir.h"
#include "common/motion/dataset.h"
#include "common/motion/rotation.h"

namespace sb::site {

Status AuditOptions::validate() const {
    auto bad = [](const std::string& m) { return Status::invalid_argument(m); };
    if (stride < 1 || stride > 10000) return bad("--stride must be in [1, 10000]");
    if (samples < 2 || samples > 100000) return bad("--samples must be in [2, 100000]");
    if (ddim_steps < 1 || ddim_steps > 1000) return bad("--ddim-steps must be in [1, 1000]");
    if (window_frames < 2) return bad("--window must be at least 2 frames");
    if (neighbours < 2 || neighbours > 10000) return bad("--neighbours must be in [2, 10000]");
    if (!(nn_quantile > 0 && nn_quantile < 1)) return bad("--nn-quantile must be in (0, 1)");
    if (loss_times.empty() || loss_times.size() > 32) {
        return bad("--loss-times needs 1 to 32 diffusion times");
    }
    for (int64_t t : loss_times) {
        if (t < 0 || t >= 1000) {
            return bad("--loss-times: " + std::to_string(t) +
                       " is not a diffusion time in [0, 1000)");
        }
    }
    if (noise_draws < 1 || noise_draws > 256) return bad("--noise-draws must be in [1, 256]");
    if (!(fpr > 0 && fpr < 1)) return bad("--fpr must be in (0, 1)");
    privacy::BootstrapOptions bootstrap_options;
    bootstrap_options.resamples = bootstrap;
    SB_RETURN_IF_ERROR(bootstrap_options.validate().with_prefix("--bootstrap"));
    if (batch < 1 || batch > 4096) return bad("--batch must be in [1, 4096]");
    for (auto [value, name] : {std::pair{max_auc, "--max-auc"},
                               {max_tpr, "--max-tpr"},
                               {max_flagged_share, "--max-flagged"}}) {
        if (!(value >= 0 && value <= 1)) return bad(std::string(name) + " must be in [0, 1]");
    }
    return {};
}

std::vector<std::vector<int>> body_parts(const motion::Skeleton& skeleton) {
    std::vector<std::vector<int>> parts;
    std::vector<int> part_of(static_cast<size_t>(skeleton.size()), -1);
    for (int j = 1; j < skeleton.size(); ++j) {
        const int parent = skeleton.joints[static_cast<size_t>(j)].parent;
        const bool starts = parent == 0 || skeleton.children(parent).size() > 1;
        if (starts) {
            part_of[static_cast<size_t>(j)] = static_cast<int>(parts.size());
            parts.emplace_back();
        } else {
            part_of[static_cast<size_t>(j)] = part_of[static_cast<size_t>(parent)];
        }
        parts[static_cast<size_t>(part_of[static_cast<size_t>(j)])].push_back(j);
    }
    return parts;
}

namespace {

// Window starts over `frames`: every half window, the last one flush with the end.
std::vector<int> window_starts(int frames, int window) {
    if (window >= frames) return {0};
    std::vector<int> starts;
    const int step = std::max(1, window / 2);
    for (int s = 0; s + window <= frames; s += step) starts.push_back(s);
    if (starts.back() + window < frames) starts.push_back(frames - window);
    return starts;
}

}  // namespace

double worst_window_part_distance(const std::vector<double>& a, const std::vector<double>& b,
                                  int frames, const std::vector<std::vector<int>>& parts,
                                  int window_frames) {
    const size_t width = a.size() / static_cast<size_t>(frames);  // (J-1) * 3
    const int window = std::min(window_frames, frames);
    // Per part, the running sum over frames of its squared joint distances.
    std::vector<std::vector<double>> cumulative(
        parts.size(), std::vector<double>(static_cast<size_t>(frames) + 1));
    for (int t = 0; t < frames; ++t) {
        const double* pa = a.data() + static_cast<size_t>(t) * width;
        const double* pb = b.data() + static_cast<size_t>(t) * width;
        for (size_t p = 0; p < parts.size(); ++p) {
            double sum = 0;
            for (int j : parts[p]) {
                const size_t k = static_cast<size_t>(j - 1) * 3;  // body frame drops the root
                for (size_t axis = 0; axis < 3; ++axis) {
                    const double d = pa[k + axis] - pb[k + axis];
                    sum += d * d;
                }
            }
            cumulative[p][static_cast<size_t>(t) + 1] = cumulative[p][static_cast<size_t>(t)] + sum;
        }
    }
    double worst = 0;
    for (int start : window_starts(frames, window)) {
        for (size_t p = 0; p < parts.size(); ++p) {
            const double sum = cumulative[p][static_cast<size_t>(start + window)] -
                               cumulative[p][static_cast<size_t>(start)];
            const double count = static_cast<double>(window) * static_cast<double>(parts[p].size());
            worst = std::max(worst, std::sqrt(sum / count));
        }
    }
    return worst;
}

namespace {

constexpr double kVelocityWeight = 1.0;  // as TrainerOptions::velocity_weight

struct ClipSet {
    motion::Dataset dataset;
    std::vector<int64_t> file_of_clip;  // [N] index of the clip's file
    int64_t files = 0;
};

Result<ClipSet> read_clips(const std::filesystem::path& dir, const model::LoadedModel& model,
                           const AuditOptions& options, const std::string& flag) {
    motion::ClipOptions clip_options;
    clip_options.fps = model.layout.fps;
    clip_options.frames = static_cast<int>(model.manifest.architecture.frames);
    clip_options.stride = options.stride;
    if (model.manifest.kind == model::ModelKind::kAdapter) {
        // An adapter's data are encoded with its base's layout (train --base).
        clip_options.layout = model.layout;
        clip_options.features.contact_joints = model.layout.contact_joints;
        clip_options.features.contact_speed = model.layout.contact_speed;
        clip_options.features.contact_height = model.layout.contact_height;
    }
    auto dataset = motion::load_clips(dir, clip_options);
    if (!dataset.ok()) return dataset.status().with_prefix(flag + " " + dir.string());
    const std::string difference = motion::describe_difference(
        model.layout, dataset->layout, "the model", flag + " " + dir.string());
    if (!difference.empty()) {
        return Status::invalid_argument(flag + " " + dir.string() +
                                        " does not match the model: " + difference);
    }
    ClipSet set;
    std::unordered_map<std::string, int64_t> file_index;
    for (const motion::Clip& clip : dataset->clips) {
        auto [it, inserted] = file_index.emplace(clip.file, set.files);
        if (inserted) ++set.files;
        set.file_of_clip.push_back(it->second);
    }
    if (set.files < 2) {
        return Status::invalid_argument(flag + " " + dir.string() + " yields clips of " +
                                        std::to_string(set.files) +
                                        " file; the audit needs at least 2 files on each side "
                                        "(its intervals resample files)");
    }
    set.dataset = std::move(*dataset);
    return set;
}

// Bytes of a clip's features, for finding held-out clips that are also training clips.
std::string_view feature_bytes(const motion::Clip& clip) {
    return {reinterpret_cast<const char*>(clip.features.data()),
            clip.features.size() * sizeof(float)};
}

Status check_disjoint(const ClipSet& training, const ClipSet& holdout,
                      const AuditOptions& options) {
    std::unordered_map<std::string_view, const motion::Clip*> seen;
    for (const motion::Clip& clip : training.dataset.clips)
        seen.emplace(feature_bytes(clip), &clip);
    for (const motion::Clip& clip : holdout.dataset.clips) {
        auto it = seen.find(feature_bytes(clip));
        if (it != seen.end()) {
            return Status::invalid_argument(
                "--holdout " + options.holdout_dir.string() + ": clip at frame " +
                std::to_string(clip.start_frame) + " of " + clip.file +
                " is also a training clip (" + it->second->file +
                "): the held-out files must be recordings the model was not trained on");
        }
    }
    return {};
}

// The training data must be the model's: the standardization it gives is the manifest's. A DP
// bundle's statistics are noisy (dp_statistics.h), so there only the clip count can be checked.
Status check_training_data(const ClipSet& training, const model::LoadedModel& model,
                           const AuditOptions& options) {
    const int64_t clips = static_cast<int64_t>(training.dataset.clips.size());
    if (model.manifest.kind == model::ModelKind::kAdapter) {
        // Standardized with the base's statistics: only the clip count (twice it, when the
        // adapter also trained on the files' mirror images) says these are its data.
        const int64_t trained = model.manifest.training.clips;
        if (clips == trained || 2 * clips == trained) return {};
        return Status::invalid_argument(
            "--data " + options.training_dir.string() + " gives " + std::to_string(clips) +
            " clips (stride " + std::to_string(options.stride) + "), the adapter was trained on " +
            std::to_string(trained) + ": pass the training directory and train's --stride");
    }
    if (model.manifest.privacy && model.manifest.privacy->statistics) {
        if (clips == model.manifest.training.clips) return {};
        return Status::invalid_argument(
            "--data " + options.training_dir.string() + " gives " + std::to_string(clips) +
            " clips (stride " + std::to_string(options.stride) + "), the model was trained on " +
            std::to_string(model.manifest.training.clips) +
            ": pass the training directory and train's --stride");
    }
    SB_ASSIGN_OR_RETURN(motion::Standardization recomputed,
                        motion::compute_standardization(training.dataset.clips, model.layout));
    if (!(recomputed == model.standardization)) {
        return Status::invalid_argument(
            "--data " + options.training_dir.string() +
            " is not the data the model was trained "
            "on: its " +
            std::to_string(clips) + " clips (stride " + std::to_string(options.stride) +
            ") give other standardization statistics than the manifest's (" +
            std::to_string(model.manifest.training.clips) +
            " clips): pass the training directory and train's --stride");
    }
    return {};
}

// [N, T, F] / [N, T, C] raw tensors of a clip set.
std::pair<at::Tensor, at::Tensor> clip_tensors(const ClipSet& set, int64_t frames, int64_t features,
                                               int64_t conditions) {
    const auto n = static_cast<int64_t>(set.dataset.clips.size());
    at::Tensor x = torch::empty({n, frames, features});
    at::Tensor c = torch::empty({n, frames, conditions});
    for (int64_t i = 0; i < n; ++i) {
        const motion::Clip& clip = set.dataset.clips[static_cast<size_t>(i)];
        std::memcpy(x[i].data_ptr<float>(), clip.features.data(),
                    clip.features.size() * sizeof(float));
        std::memcpy(c[i].data_ptr<float>(), clip.condition.data(),
                    clip.condition.size() * sizeof(float));
    }
    return {x, c};
}

// Body-frame joint positions of each motion given by raw features [N, T, F]: the path does not
// matter there, so the motions are decoded with a zero condition.
Result<std::vector<std::vector<double>>> body_frames(const model::LoadedModel& model,
                                                     const at::Tensor& features_raw) {
    const at::Tensor f = features_raw.contiguous();
    const int64_t n = f.size(0), frames = f.size(1);
    const auto joints = static_cast<size_t>(model.layout.skeleton.size());
    std::vector<std::vector<double>> out;
    out.reserve(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
        motion::EncodedMotion encoded;
        encoded.frames = static_cast<int>(frames);
        const float* x = f[i].data_ptr<float>();
        encoded.features.assign(x, x + f[i].numel());
        encoded.condition.assign(static_cast<size_t>(frames * model.layout.condition_dim()), 0.0f);
        SB_ASSIGN_OR_RETURN(motion::Motion m, motion::decode_motion(model.layout, encoded));
        const std::vector<double> positions = diffusion::joint_positions(m);
        std::vector<double> headings;
        for (int t = 0; t < m.frames(); ++t) {
            headings.push_back(motion::split_heading(m.rotation(t, 0)).heading);
        }
        out.push_back(metrics::body_frame_positions(positions, static_cast<size_t>(frames), joints,
                                                    headings));
    }
    return out;
}

struct Neighbours {
    double nearest = 0;  // metres
    double ratio = 0;    // nearest / mean of the k nearest
};

Neighbours nearest_neighbours(const std::vector<double>& query,
                              const std::vector<std::vector<double>>& reference, int frames,
                              const std::vector<std::vector<int>>& parts, int window, int k) {
    std::vector<double> d;
    d.reserve(reference.size());
    for (const auto& r : reference) {
        d.push_back(worst_window_part_distance(query, r, frames, parts, window));
    }
    const size_t kk = std::min(d.size(), static_cast<size_t>(k));
    std::partial_sort(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(kk), d.end());
    double mean = 0;
    for (size_t i = 0; i < kk; ++i) mean += d[i];
    mean /= static_cast<double>(kk);
    return {d[0], mean > 0 ? d[0] / mean : 0.0};
}

double median(std::vector<double> values) { return privacy::quantile(std::move(values), 0.5); }

// The model's samples on the paths of random training clips: raw features [N, T, F].
at::Tensor generate_samples(const model::LoadedModel& model, const at::Tensor& condition_raw,
                            const AuditOptions& options, std::vector<int64_t>& path_clips) {
    const auto& architecture = model.manifest.architecture;
    diffusion::CosineSchedule schedule;
    auto grid = diffusion::make_ddim_grid(schedule.alpha_bars(), options.ddim_steps);
    TORCH_CHECK(grid.ok(), grid.status().message());
    std::mt19937_64 rng(options.seed);
    const auto n_clips = static_cast<uint64_t>(condition_raw.size(0));
    for (int i = 0; i < options.samples; ++i)
        path_clips.push_back(static_cast<int64_t>(rng() % n_clips));
    at::Generator generator = at::detail::createCPUGenerator(options.seed * 1'000'003ULL + 7);
    const diffusion::StyleModel view{model.manifest.style, model.denoiser, &model.layout,
                                     &model.standardization};
    std::vector<at::Tensor> out;
    for (int begin = 0; begin < options.samples; begin += options.batch) {
        const int count = std::min(options.batch, options.samples - begin);
        at::Tensor index = torch::tensor(
            std::vector<int64_t>(path_clips.begin() + begin, path_clips.begin() + begin + count),
            torch::kLong);
        at::Tensor condition = condition_raw.index_select(0, index);
        diffusion::StyleSampler sampler(view, condition, *grid);
        at::Tensor noise = at::randn({count, architecture.frames, architecture.feature_dim},
                                     generator, condition.options());
        out.push_back(sampler.decode(noise));
    }
    return torch::cat(out);
}

// The denoiser of the manifest's architecture as train initialized it (the manifest's seed,
// before any step): what the model was before it saw data, the reference of the calibrated score.
// For an adapter: its base bound to the public style the adapter started from.
model::Denoiser initial_denoiser(const model::LoadedModel& model) {
    if (model.manifest.kind == model::ModelKind::kAdapter && model.base) {
        const auto& styles = model.base->base_styles;
        const auto row =
            std::find(styles.begin(), styles.end(), model.manifest.adapter->init_style) -
            styles.begin();
        auto reference = model::make_frozen_denoiser(model.manifest.architecture,
                                                     model::parameter_tensors(*model.denoiser));
        TORCH_CHECK(reference.ok(), reference.status().message());
        (*reference)->set_style((*reference)->table_style(1 + row));
        return *reference;
    }
    torch::manual_seed(static_cast<uint64_t>(model.manifest.training.seed));
    model::Denoiser reference(model.manifest.architecture);
    reference->eval();
    for (auto& p : reference->parameters()) p.set_requires_grad(false);
    return reference;
}

struct Losses {
    at::Tensor model;      // [N, times] float64
    at::Tensor reference;  // [N, times] float64, the initial denoiser on the same noisy inputs
};

// Per clip and loss time: the denoising loss averaged over `noise_draws` noises, of the model
// and of its initialization on the same noisy inputs.
Losses denoising_losses(const model::LoadedModel& model, model::Denoiser reference,
                        const at::Tensor& features_raw, const at::Tensor& condition_raw,
                        const AuditOptions& options, at::Generator& generator) {
    const diffusion::Standardizer standardizer(model.standardization);
    const at::Tensor x0_all = standardizer.features_to_model(features_raw);
    const at::Tensor cond_all = standardizer.condition_to_model(condition_raw);
    diffusion::CosineSchedule schedule;
    const int64_t n = x0_all.size(0);
    const auto times = static_cast<int64_t>(options.loss_times.size());
    Losses out{torch::zeros({n, times}, torch::kDouble), torch::zeros({n, times}, torch::kDouble)};
    torch::NoGradGuard no_grad;
    model::Denoiser denoiser = model.denoiser;  // a shared handle: forward is not const
    auto velocity = [](const at::Tensor& x) { return x.slice(1, 1) - x.slice(1, 0, -1); };
    auto loss = [&](const at::Tensor& predicted, const at::Tensor& x0) {
        at::Tensor x0_term = (predicted - x0).pow(2).mean(std::vector<int64_t>{1, 2});
        at::Tensor velocity_term =
            (velocity(predicted) - velocity(x0)).pow(2).mean(std::vector<int64_t>{1, 2});
        return (x0_term + kVelocityWeight * velocity_term).to(torch::kDouble);  // [B]
    };
    for (int64_t begin = 0; begin < n; begin += options.batch) {
        const int64_t count = std::min<int64_t>(options.batch, n - begin);
        const at::Tensor x0 = x0_all.narrow(0, begin, count);
        const at::Tensor cond = cond_all.narrow(0, begin, count);
        for (int64_t ti = 0; ti < times; ++ti) {
            at::Tensor t =
                torch::full({count}, options.loss_times[static_cast<size_t>(ti)], torch::kLong);
            at::Tensor model_sum = torch::zeros({count}, torch::kDouble);
            at::Tensor reference_sum = torch::zeros({count}, torch::kDouble);
            for (int d = 0; d < options.noise_draws; ++d) {
                at::Tensor noise = at::randn(x0.sizes(), generator, x0.options());
                at::Tensor x_t = diffusion::q_sample(schedule, x0, t, noise);
                model_sum += loss(denoiser->forward(x_t, t, cond), x0);
                reference_sum += loss(reference->forward(x_t, t, cond), x0);
            }
            out.model.narrow(0, begin, count).select(1, ti).copy_(model_sum / options.noise_draws);
            out.reference.narrow(0, begin, count)
                .select(1, ti)
                .copy_(reference_sum / options.noise_draws);
        }
    }
    return out;
}

// Membership scores [N, times] (higher = more member-like): the raw attack's -loss, or the
// calibrated log(reference loss / model loss), how much training lowered this clip's loss.
at::Tensor membership_scores(const Losses& losses, bool calibrated) {
    return calibrated ? losses.reference.log() - losses.model.log() : -losses.model;
}

// Column ti of scores [N, times], or their mean over times for ti < 0.
std::vector<double> column(const at::Tensor& scores, int64_t ti) {
    at::Tensor c = (ti < 0 ? scores.mean(1) : scores.select(1, ti)).contiguous();
    return {c.data_ptr<double>(), c.data_ptr<double>() + c.numel()};
}

std::string percent(double share) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.1f%%", 100.0 * share);
    return text;
}

}  // namespace

Result<AuditReport> run_audit(const AuditOptions& options,
                              const std::function<void(const std::string&)>& log) {
    auto say = [&](const std::string& line) {
        if (log) log(line);
    };
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(model::LoadedModel model,
                        model::load_model_dir(options.model_dir,
                                              options.base_dir.empty()
                                                  ? model::BaseLocator{}
                                                  : model::fixed_base_locator(options.base_dir)));
    const auto& architecture = model.manifest.architecture;
    SB_ASSIGN_OR_RETURN(ClipSet training,
                        read_clips(options.training_dir, model, options, "--data"));
    SB_ASSIGN_OR_RETURN(ClipSet holdout,
                        read_clips(options.holdout_dir, model, options, "--holdout"));
    SB_RETURN_IF_ERROR(check_training_data(training, model, options));
    SB_RETURN_IF_ERROR(check_disjoint(training, holdout, options));

    AuditReport report;
    report.options = options;
    report.style = model.manifest.style;
    report.parameters =
        model.manifest.kind == model::ModelKind::kAdapter
            ? model::adapter_parameter_count(
                  architecture, model::parse_adapter_kind(model.manifest.adapter->kind).value())
            : model::parameter_count(architecture);
    report.privacy = model.manifest.privacy;
    report.frames = static_cast<int>(architecture.frames);
    report.training_clips = static_cast<int64_t>(training.dataset.clips.size());
    report.training_files = training.files;
    report.holdout_clips = static_cast<int64_t>(holdout.dataset.clips.size());
    report.holdout_files = holdout.files;
    const auto parts = body_parts(model.layout.skeleton);
    for (const auto& part : parts) {
        report.body_parts.push_back(
            model.layout.skeleton.joints[static_cast<size_t>(part.front())].name);
    }
    report.windows = static_cast<int>(window_starts(report.frames, options.window_frames).size());
    say("audit: " + std::to_string(report.training_clips) + " training clips from " +
        std::to_string(report.training_files) + " files, " + std::to_string(report.holdout_clips) +
        " held-out clips from " + std::to_string(report.holdout_files) + " files");

    const auto [train_x, train_c] = clip_tensors(
        training, architecture.frames, architecture.feature_dim, architecture.condition_dim);
    const auto [hold_x, hold_c] = clip_tensors(
        holdout, architecture.frames, architecture.feature_dim, architecture.condition_dim);

    // 1. Copies: the nearest-neighbour ratio test, calibrated on the held-out clips.
    say("audit: sampling " + std::to_string(options.samples) + " motions (" +
        std::to_string(options.ddim_steps) + " DDIM steps)");
    std::vector<int64_t> path_clips;
    const at::Tensor samples = generate_samples(model, train_c, options, path_clips);
    if (!torch::isfinite(samples).all().item<bool>()) {
        return Status::internal(options.model_dir.string() +
                                ": the model's samples are not finite");
    }
    SB_ASSIGN_OR_RETURN(auto sample_body, body_frames(model, samples));
    SB_ASSIGN_OR_RETURN(auto train_body, body_frames(model, train_x));
    SB_ASSIGN_OR_RETURN(auto hold_body, body_frames(model, hold_x));
    say("audit: nearest neighbours in the body frame");
    std::vector<double> holdout_ratios;
    for (const auto& clip : hold_body) {
        holdout_ratios.push_back(nearest_neighbours(clip, train_body, report.frames, parts,
                                                    options.window_frames, options.neighbours)
                                     .ratio);
    }
    report.nn_threshold = privacy::quantile(holdout_ratios, options.nn_quantile);
    report.median_holdout_ratio = median(holdout_ratios);
    int64_t closer = 0;
    for (const auto& sample : sample_body) {
        const Neighbours to_training = nearest_neighbours(
            sample, train_body, report.frames, parts, options.window_frames, options.neighbours);
        const Neighbours to_holdout =
            nearest_neighbours(sample, hold_body, report.frames, parts, options.window_frames, 2);
        report.nearest_training_cm.push_back(100.0 * to_training.nearest);
        report.nearest_holdout_cm.push_back(100.0 * to_holdout.nearest);
        report.ratio.push_back(to_training.ratio);
        report.nn_flagged += to_training.ratio < report.nn_threshold;
        closer += to_training.nearest < to_holdout.nearest;
    }
    report.closer_to_training_share =
        static_cast<double>(closer) / static_cast<double>(options.samples);

    // 2. Membership: the loss threshold attack, calibrated by the model's initialization.
    say("audit: denoising losses of every clip");
    at::Generator generator = at::detail::createCPUGenerator(options.seed * 1'000'003ULL + 11);
    const model::Denoiser reference = initial_denoiser(model);
    const Losses train_losses =
        denoising_losses(model, reference, train_x, train_c, options, generator);
    const Losses hold_losses =
        denoising_losses(model, reference, hold_x, hold_c, options, generator);
    for (const Losses* l : {&train_losses, &hold_losses}) {
        if (!torch::isfinite(l->model).all().item<bool>() || !(l->model > 0).all().item<bool>() ||
            !(l->reference > 0).all().item<bool>()) {
            return Status::internal(options.model_dir.string() +
                                    ": the model's losses are not finite and positive");
        }
    }
    report.mean_loss_training = train_losses.model.mean().item<double>();
    report.mean_loss_holdout = hold_losses.model.mean().item<double>();
    const at::Tensor train_scores = membership_scores(train_losses, /*calibrated=*/true);
    const at::Tensor hold_scores = membership_scores(hold_losses, /*calibrated=*/true);
    privacy::ScoredRecords members{column(train_scores, -1), training.file_of_clip};
    privacy::ScoredRecords non_members{column(hold_scores, -1), holdout.file_of_clip};
    privacy::BootstrapOptions bootstrap;
    bootstrap.resamples = options.bootstrap;
    bootstrap.seed = options.seed;
    SB_ASSIGN_OR_RETURN(report.membership,
                        privacy::membership_test(members, non_members, options.fpr, bootstrap));
    for (size_t ti = 0; ti < options.loss_times.size(); ++ti) {
        report.auc_by_time.push_back(
            privacy::roc_auc(column(train_scores, static_cast<int64_t>(ti)),
                             column(hold_scores, static_cast<int64_t>(ti))));
    }
    report.uncalibrated_auc = privacy::roc_auc(column(membership_scores(train_losses, false), -1),
                                               column(membership_scores(hold_losses, false), -1));

    // The summary and the verdict.
    model::AuditRecord& r = report.record;
    r.weights_sha256 = model.manifest.weights_sha256;
    r.seed = static_cast<int64_t>(options.seed);
    r.samples = options.samples;
    r.training_clips = report.training_clips;
    r.training_files = report.training_files;
    r.holdout_clips = report.holdout_clips;
    r.holdout_files = report.holdout_files;
    r.median_training_cm = median(report.nearest_training_cm);
    r.median_holdout_cm = median(report.nearest_holdout_cm);
    r.nn_threshold = report.nn_threshold;
    r.nn_flagged = report.nn_flagged;
    r.auc = report.membership.auc;
    r.auc_low = report.membership.auc_interval.low;
    r.auc_high = report.membership.auc_interval.high;
    r.fpr = options.fpr;
    r.tpr = report.membership.tpr;
    r.tpr_low = report.membership.tpr_interval.low;
    r.tpr_high = report.membership.tpr_interval.high;
    r.max_auc = options.max_auc;
    r.max_tpr = options.max_tpr;
    r.max_flagged_share = options.max_flagged_share;
    r.verdict = model::audit_verdict(r);
    char line[200];
    if (r.auc > r.max_auc) {
        std::snprintf(line, sizeof(line), "membership AUC %.3f > --max-auc %.3f", r.auc, r.max_auc);
        report.failures.push_back(line);
    }
    if (r.tpr > r.max_tpr) {
        std::snprintf(line, sizeof(line), "TPR at %s FPR %.3f > --max-tpr %.3f",
                      percent(r.fpr).c_str(), r.tpr, r.max_tpr);
        report.failures.push_back(line);
    }
    const double flagged_share = static_cast<double>(r.nn_flagged) / static_cast<double>(r.samples);
    if (static_cast<double>(r.nn_flagged) >
        r.max_flagged_share * static_cast<double>(r.samples) + 1e-9) {
        std::snprintf(line, sizeof(line),
                      "%lld of %lld samples (%s) flagged as copies > --max-flagged %s",
                      static_cast<long long>(r.nn_flagged), static_cast<long long>(r.samples),
                      percent(flagged_share).c_str(), percent(r.max_flagged_share).c_str());
        report.failures.push_back(line);
    }
    SB_RETURN_IF_ERROR(model::validate(r).with_prefix("audit summary"));
    return report;
}

Result<std::string> attach_audit_summary(std::string_view manifest_bytes,
                                         std::string_view summary_json) {
    auto document = json::parse(summary_json);
    if (!document.ok()) return document.status().with_prefix("audit summary");
    auto parsed = model::audit_record_from_json(*document);
    if (!parsed.ok()) return parsed.status().with_prefix("audit summary");
    const model::AuditRecord& record = *parsed;
    SB_ASSIGN_OR_RETURN(model::Manifest manifest, model::parse_manifest(manifest_bytes));
    if (record.weights_sha256 != manifest.weights_sha256) {
        return Status::invalid_argument(
            "the audit is of other weights (" + record.weights_sha256.substr(0, 12) +
            "..., the model's are " + manifest.weights_sha256.substr(0, 12) +
            "...): run site_trainer audit on this model");
    }
    if (record.verdict != "pass") {
        return Status::invalid_argument(
            "the audit failed, and a failed audit is not published: retrain (e.g. with "
            "--dp-epsilon) and audit again");
    }
    manifest.format_version = model::kManifestFormatVersion;
    manifest.audit = record;
    return model::serialize_manifest(manifest);
}

json::Value to_json(const AuditReport& report) {
    const AuditOptions& o = report.options;
    json::Object out;
    out["style"] = report.style;
    out["parameters"] = report.parameters;
    out["privacy"] = report.privacy ? model::to_json(*report.privacy) : json::Value(nullptr);
    out["frames"] = report.frames;
    out["summary"] = model::to_json(report.record);
    out["verdict"] = report.record.verdict;
    json::Array failures;
    for (const auto& f : report.failures) failures.emplace_back(f);
    out["failures"] = std::move(failures);

    json::Object protocol;
    protocol["stride"] = o.stride;
    protocol["ddim_steps"] = o.ddim_steps;
    protocol["window_frames"] = o.window_frames;
    protocol["windows"] = report.windows;
    json::Array parts;
    for (const auto& p : report.body_parts) parts.emplace_back(p);
    protocol["body_parts"] = std::move(parts);
    protocol["neighbours"] = o.neighbours;
    protocol["nn_quantile"] = o.nn_quantile;
    json::Array times;
    for (int64_t t : o.loss_times) times.emplace_back(t);
    protocol["loss_times"] = std::move(times);
    protocol["noise_draws"] = o.noise_draws;
    protocol["bootstrap"] = o.bootstrap;
    protocol["distance"] =
        "RMS joint distance (cm) in the root-aligned body frame, the largest over temporal windows "
        "and body parts";
    protocol["samples_on"] = "root paths of random training clips";
    out["protocol"] = std::move(protocol);

    json::Object nn;
    nn["threshold"] = report.nn_threshold;
    nn["flagged"] = report.nn_flagged;
    nn["closer_to_training_share"] = report.closer_to_training_share;
    nn["median_holdout_ratio"] = report.median_holdout_ratio;
    auto array = [](const std::vector<double>& v) {
        json::Array a;
        for (double x : v) a.emplace_back(x);
        return a;
    };
    nn["nearest_training_cm"] = array(report.nearest_training_cm);
    nn["nearest_holdout_cm"] = array(report.nearest_holdout_cm);
    nn["ratio"] = array(report.ratio);
    out["nearest_neighbours"] = std::move(nn);

    json::Object membership;
    membership["auc"] = report.membership.auc;
    membership["auc_interval"] =
        json::Array{report.membership.auc_interval.low, report.membership.auc_interval.high};
    membership["tpr"] = report.membership.tpr;
    membership["tpr_interval"] =
        json::Array{report.membership.tpr_interval.low, report.membership.tpr_interval.high};
    membership["fpr"] = report.membership.fpr;
    membership["auc_by_time"] = array(report.auc_by_time);
    membership["mean_loss_training"] = report.mean_loss_training;
    membership["mean_loss_holdout"] = report.mean_loss_holdout;
    membership["uncalibrated_auc"] = report.uncalibrated_auc;
    membership["score"] = "log(initial model's loss / model's loss), averaged over times";
    out["membership"] = std::move(membership);
    return out;
}

std::string format_audit_report(const AuditReport& report) {
    const AuditOptions& o = report.options;
    const model::AuditRecord& r = report.record;
    std::string out;
    char line[512];
    auto add = [&](const char* format, auto... args) {
        std::snprintf(line, sizeof(line), format, args...);
        out += line;
    };
    add("memorization audit of '%s' (%lld parameters, %s)\n", report.style.c_str(),
        static_cast<long long>(report.parameters),
        report.privacy
            ? ("DP-SGD epsilon " + std::to_string(report.privacy->epsilon) + " at delta " +
               std::to_string(report.privacy->delta) + " per " + report.privacy->unit)
                  .c_str()
            : "no DP");
    add("data: %lld training clips from %lld files, %lld held-out clips from %lld files; %d "
        "frames, "
        "stride %d\n",
        static_cast<long long>(report.training_clips),
        static_cast<long long>(report.training_files), static_cast<long long>(report.holdout_clips),
        static_cast<long long>(report.holdout_files), report.frames, o.stride);
    add("copies: %d samples (DDIM %d steps, paths of random training clips, seed %llu); distance = "
        "RMS joint distance in the root-aligned body frame, worst of %d windows of %d frames x %zu "
        "body parts\n",
        o.samples, o.ddim_steps, static_cast<unsigned long long>(o.seed), report.windows,
        std::min(o.window_frames, report.frames), report.body_parts.size());
    add("  nearest training clip: median %.2f cm; nearest held-out clip: median %.2f cm; samples "
        "nearer a training clip: %s\n",
        r.median_training_cm, r.median_holdout_cm,
        percent(report.closer_to_training_share).c_str());
    add("  ratio test (nearest / mean of %d nearest training clips): threshold %.3f (%s of "
        "held-out "
        "clips below it; their median %.3f); flagged %lld of %d (%s, max %s)\n",
        static_cast<int>(std::min<int64_t>(o.neighbours, report.training_clips)),
        report.nn_threshold, percent(o.nn_quantile).c_str(), report.median_holdout_ratio,
        static_cast<long long>(r.nn_flagged), o.samples,
        percent(static_cast<double>(r.nn_flagged) / o.samples).c_str(),
        percent(r.max_flagged_share).c_str());
    std::string times;
    for (size_t i = 0; i < o.loss_times.size(); ++i) {
        times += (i ? ", " : "") + std::to_string(o.loss_times[i]);
    }
    add("membership: denoising loss at t = %s, %d noises each; mean loss training %.4f, held-out "
        "%.4f; score = log(loss of the model's initialization / loss of the model)\n",
        times.c_str(), o.noise_draws, report.mean_loss_training, report.mean_loss_holdout);
    add("  ROC AUC %.3f [%.3f, %.3f] (max %.3f); TPR at %s FPR %.3f [%.3f, %.3f] (max %.3f); 95%% "
        "bootstrap over files, %d resamples\n",
        r.auc, r.auc_low, r.auc_high, r.max_auc, percent(r.fpr).c_str(), r.tpr, r.tpr_low,
        r.tpr_high, r.max_tpr, o.bootstrap);
    std::string by_time;
    for (size_t i = 0; i < report.auc_by_time.size(); ++i) {
        std::snprintf(line, sizeof(line), "%st=%lld %.3f", i ? ", " : "",
                      static_cast<long long>(o.loss_times[i]), report.auc_by_time[i]);
        by_time += line;
    }
    add("  AUC per time: %s; uncalibrated (-loss) AUC %.3f (also what the standardization "
        "statistics and any shift between the two sets of files tell)\n",
        by_time.c_str(), report.uncalibrated_auc);
    add("verdict: %s", r.verdict.c_str());
    for (size_t i = 0; i < report.failures.size(); ++i) {
        add("%s%s", i ? "; " : " (", report.failures[i].c_str());
    }
    out += report.failures.empty() ? "\n" : ")\n";
    if (!report.privacy) {
        out += "note: without DP-SGD this audit is empirical: a pass is not a guarantee\n";
    }
    return out;
}

}  // namespace sb::site
