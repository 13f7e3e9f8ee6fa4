#include "examples/evaluate/evaluation.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <utility>

#include "common/diffusion/bridge.h"
#include "common/diffusion/keyframes.h"
#include "common/diffusion/schedule.h"
#include "common/metrics/frechet.h"
#include "common/metrics/motion_metrics.h"
#include "common/metrics/posture.h"
#include "common/model/model_dir.h"
#include "common/motion/dataset.h"
#include "common/motion/rotation.h"
#include "coordinator/store/model_store.h"
#include "site_trainer/audit.h"

namespace sb::eval {
namespace {

using diffusion::TransferMethod;

std::string method_name(TransferMethod m) {
    return std::string(diffusion::transfer_method_name(m));
}

// The rows of the tables: the untransferred sources, each method, then the "generated"
// reference when asked for.
std::vector<std::string> row_names(const EvaluationOptions& options) {
    std::vector<std::string> names = {kSourceRow};
    for (TransferMethod method : options.methods) names.push_back(method_name(method));
    if (options.generated) names.emplace_back(kGeneratedRow);
    if (options.restyled) names.emplace_back(kRestyledRow);
    return names;
}

// Everything the protocol needs of one style: its model and its held-out clips, split into
// sources and references, with the motions' positions and derived metric rows.
struct StyleData {
    coord::StoredModel stored;
    model::LoadedModel model;
    int clips_available = 0;
    at::Tensor features;                        // [N, T, F] raw, the sources
    at::Tensor condition;                       // [N, T, C] raw
    std::vector<std::vector<int>> keyframes;    // KMCG keyframes of each source
    std::vector<double> source_dynamics;        // FMD rows of the sources
    std::vector<double> reference_dynamics;     // FMD rows of the references
    std::vector<double> source_body;            // body FMD rows of the sources
    std::vector<double> reference_body;         // body FMD rows of the references
    std::vector<double> source_poses;           // FPD rows of the sources
    std::vector<std::vector<int>> unpinned;     // per source: salient frames KMCG does not pin
    std::vector<double> source_unpinned_poses;  // FPD (unpinned) rows of the sources
    std::vector<double> source_keyframe_poses;  // hip-centred poses at the KMCG keyframes
    std::vector<std::vector<double>> reference_postures;  // posture vector of each reference
    double source_skating = 0;

    diffusion::StyleModel view() const {
        return {stored.style, model.denoiser, &model.layout, &model.standardization};
    }
};

// World joint positions of motions given as raw features and condition [N, T, F] / [N, T, C].
struct Posed {
    std::vector<std::vector<double>> positions;  // per motion [T*J*3], metres
    std::vector<std::vector<double>> headings;   // per motion [T], the root's, radians about +Y
};

Result<Posed> motion_positions(const motion::FeatureLayout& layout, const at::Tensor& features,
                               const at::Tensor& condition) {
    const at::Tensor f = features.contiguous();
    const at::Tensor c = condition.contiguous();
    const int64_t n = f.size(0), frames = f.size(1);
    Posed out;
    for (int64_t i = 0; i < n; ++i) {
        motion::EncodedMotion encoded;
        encoded.frames = static_cast<int>(frames);
        const float* fp = f[i].data_ptr<float>();
        const float* cp = c[i].data_ptr<float>();
        encoded.features.assign(fp, fp + f[i].numel());
        encoded.condition.assign(cp, cp + c[i].numel());
        SB_ASSIGN_OR_RETURN(motion::Motion m, motion::decode_motion(layout, encoded));
        out.positions.push_back(diffusion::joint_positions(m));
        std::vector<double> headings;
        for (int t = 0; t < m.frames(); ++t)
            headings.push_back(motion::split_heading(m.rotation(t, 0)).heading);
        out.headings.push_back(std::move(headings));
    }
    return out;
}

struct MotionRows {
    std::vector<double> dynamics;  // world frame, 2J per row
    std::vector<double> body;      // body frame (body_frame_positions), 2(J-1) per row
    std::vector<double> poses;
    std::vector<std::vector<double>> postures;  // per motion: mean body-frame pose, (J-1)*3
    double skating = 0;                         // mean over motions
};

// The path-free posture classifier over the styles' reference postures (metrics/posture.h).
struct PostureClassifier {
    std::vector<std::string> styles;
    metrics::NearestCentroid centroids;

    size_t index_of(const std::string& style) const {
        return static_cast<size_t>(std::find(styles.begin(), styles.end(), style) - styles.begin());
    }
};

MotionRows metric_rows(const Posed& posed, const motion::FeatureLayout& layout,
                       const EvaluationOptions& options) {
    MotionRows rows;
    const auto& positions = posed.positions;
    const size_t joints = static_cast<size_t>(layout.joints());
    const std::vector<int> feet = layout.contact_indices();
    for (size_t i = 0; i < positions.size(); ++i) {
        const auto& p = positions[i];
        const size_t frames = p.size() / (joints * 3);
        const auto dynamics = metrics::dynamics_features(p, frames, joints, layout.fps);
        rows.dynamics.insert(rows.dynamics.end(), dynamics.begin(), dynamics.end());
        const auto body = metrics::dynamics_features(
            metrics::body_frame_positions(p, frames, joints, posed.headings[i]), frames, joints - 1,
            layout.fps);
        rows.body.insert(rows.body.end(), body.begin(), body.end());
        rows.postures.push_back(
            metrics::mean_pose(metrics::body_frame_positions(p, frames, joints, posed.headings[i]),
                               frames, (joints - 1) * 3));
        const auto saliency = diffusion::summed_joint_acceleration(p, frames, joints, layout.fps);
        const auto salient = diffusion::select_keyframes(
            saliency, {.per_150_frames = options.fpd_poses, .min_gap = options.transfer.min_gap});
        const auto poses = metrics::hip_centred_poses(p, frames, joints, salient);
        rows.poses.insert(rows.poses.end(), poses.begin(), poses.end());
        rows.skating += metrics::foot_skating(p, frames, joints, feet, layout.fps);
    }
    if (!positions.empty()) rows.skating /= static_cast<double>(positions.size());
    return rows;
}

std::vector<std::vector<int>> keyframes_of(const std::vector<std::vector<double>>& positions,
                                           const motion::FeatureLayout& layout,
                                           const diffusion::TransferOptions& t) {
    std::vector<std::vector<int>> out;
    const size_t joints = static_cast<size_t>(layout.joints());
    for (const auto& p : positions) {
        const size_t frames = p.size() / (joints * 3);
        out.push_back(diffusion::select_keyframes(
            diffusion::summed_joint_acceleration(p, frames, joints, layout.fps),
            {.per_150_frames = t.keyframes, .min_gap = t.min_gap}));
    }
    return out;
}

// Salient frames of each motion (twice the FPD count, half the gap) that lie more than half a
// keyframe gap from every one of its KMCG keyframes.
std::vector<std::vector<int>> unpinned_frames_of(const std::vector<std::vector<double>>& positions,
                                                 const std::vector<std::vector<int>>& keyframes,
                                                 const motion::FeatureLayout& layout,
                                                 const EvaluationOptions& options) {
    const size_t joints = static_cast<size_t>(layout.joints());
    const int half_gap = std::max(1, options.transfer.min_gap / 2);
    std::vector<std::vector<int>> out;
    for (size_t i = 0; i < positions.size(); ++i) {
        const size_t frames = positions[i].size() / (joints * 3);
        const auto salient = diffusion::select_keyframes(
            diffusion::summed_joint_acceleration(positions[i], frames, joints, layout.fps),
            {.per_150_frames = 2.0 * options.fpd_poses, .min_gap = half_gap});
        std::vector<int> kept;
        for (int f : salient) {
            const bool near_key = std::any_of(keyframes[i].begin(), keyframes[i].end(),
                                              [&](int k) { return std::abs(f - k) <= half_gap; });
            if (!near_key) kept.push_back(f);
        }
        out.push_back(std::move(kept));
    }
    return out;
}

std::vector<double> poses_at(const std::vector<std::vector<double>>& positions,
                             const std::vector<std::vector<int>>& frames_of_interest,
                             const motion::FeatureLayout& layout) {
    const size_t joints = static_cast<size_t>(layout.joints());
    std::vector<double> rows;
    for (size_t i = 0; i < positions.size(); ++i) {
        const size_t frames = positions[i].size() / (joints * 3);
        const auto poses =
            metrics::hip_centred_poses(positions[i], frames, joints, frames_of_interest[i]);
        rows.insert(rows.end(), poses.begin(), poses.end());
    }
    return rows;
}

at::Tensor stack_clips(const std::vector<motion::Clip>& clips, size_t begin, size_t end,
                       bool features, int64_t frames, int64_t width) {
    std::vector<at::Tensor> rows;
    for (size_t i = begin; i < end; ++i) {
        const auto& v = features ? clips[i].features : clips[i].condition;
        rows.push_back(torch::tensor(v).view({frames, width}));
    }
    return torch::stack(rows);
}

Result<StyleData> load_style(const EvaluationOptions& options, const std::string& style) {
    StyleData data;
    SB_ASSIGN_OR_RETURN(data.stored, coord::find_model(options.store, style));
    SB_ASSIGN_OR_RETURN(
        data.model,
        model::load_model_dir(data.stored.dir, [models = coord::models_dir_of(data.stored.dir)](
                                                   const model::AdapterRecord& r) {
            return coord::find_base_dir(models, r.base, r.base_sha256);
        }));
    const motion::FeatureLayout& layout = data.model.layout;
    const int frames = static_cast<int>(data.model.manifest.architecture.frames);
    motion::ClipOptions clip_options;
    clip_options.fps = layout.fps;
    clip_options.frames = frames;
    clip_options.stride = frames;  // non-overlapping: samples as independent as the data allow
    clip_options.features.contact_joints = layout.contact_joints;
    clip_options.features.contact_speed = layout.contact_speed;
    clip_options.features.contact_height = layout.contact_height;
    const std::filesystem::path dir = options.data_root / style;
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset, motion::load_clips(dir, clip_options));
    const std::string difference = motion::describe_difference(
        dataset.layout, layout, "held-out data " + dir.string(), "model '" + style + "'");
    if (!difference.empty()) return Status::invalid_argument(difference);
    data.clips_available = static_cast<int>(dataset.clips.size());
    const size_t wanted = static_cast<size_t>(options.sources + options.references);
    if (dataset.clips.size() < wanted) {
        return Status::invalid_argument(
            dir.string() + ": " + std::to_string(dataset.clips.size()) + " clips of " +
            std::to_string(frames) + " frames, the protocol needs " + std::to_string(wanted) +
            " (" + std::to_string(options.sources) + " sources + " +
            std::to_string(options.references) +
            " references): generate more held-out motions or lower --sources/--references");
    }
    const int64_t f = layout.feature_dim(), c = layout.condition_dim();
    const size_t s = static_cast<size_t>(options.sources);
    data.features = stack_clips(dataset.clips, 0, s, true, frames, f);
    data.condition = stack_clips(dataset.clips, 0, s, false, frames, c);
    SB_ASSIGN_OR_RETURN(const Posed source_posed,
                        motion_positions(layout, data.features, data.condition));
    const auto& source_positions = source_posed.positions;
    const at::Tensor ref_features = stack_clips(dataset.clips, s, wanted, true, frames, f);
    const at::Tensor ref_condition = stack_clips(dataset.clips, s, wanted, false, frames, c);
    SB_ASSIGN_OR_RETURN(const Posed reference_posed,
                        motion_positions(layout, ref_features, ref_condition));
    const MotionRows source_rows = metric_rows(source_posed, layout, options);
    const MotionRows reference_rows = metric_rows(reference_posed, layout, options);
    data.source_dynamics = source_rows.dynamics;
    data.source_body = source_rows.body;
    data.source_poses = source_rows.poses;
    data.source_skating = source_rows.skating;
    data.reference_dynamics = reference_rows.dynamics;
    data.reference_body = reference_rows.body;
    data.reference_postures = reference_rows.postures;
    data.keyframes = keyframes_of(source_positions, layout, options.transfer);
    data.unpinned = unpinned_frames_of(source_positions, data.keyframes, layout, options);
    data.source_unpinned_poses = poses_at(source_positions, data.unpinned, layout);
    data.source_keyframe_poses = poses_at(source_positions, data.keyframes, layout);
    return data;
}

Result<double> frechet(const std::vector<double>& a, const std::vector<double>& b, size_t dim,
                       const std::string& what) {
    auto d = metrics::frechet_distance(a, b, dim);
    if (!d.ok()) return d.status().with_prefix(what);
    return *d;
}

// Mean over clips of the per-frame L2 between a and b in `standardizer`'s units.
double cycle_l2(const diffusion::Standardizer& standardizer, const at::Tensor& a,
                const at::Tensor& b) {
    const at::Tensor sa = standardizer.features_to_model(a).contiguous();
    const at::Tensor sb = standardizer.features_to_model(b).contiguous();
    const int64_t n = a.size(0), frames = a.size(1), f = a.size(2);
    double total = 0.0;
    for (int64_t i = 0; i < n; ++i) {
        const float* pa = sa[i].data_ptr<float>();
        const float* pb = sb[i].data_ptr<float>();
        total += metrics::mean_frame_l2({pa, static_cast<size_t>(frames * f)},
                                        {pb, static_cast<size_t>(frames * f)},
                                        static_cast<size_t>(frames), static_cast<size_t>(f));
    }
    return total / static_cast<double>(n);
}

Result<PairResult> evaluate_pair(const EvaluationOptions& options, const diffusion::DdimGrid& grid,
                                 const StyleData& a, const StyleData& b,
                                 const PostureClassifier& classifier,
                                 const std::function<void(const std::string&)>& log) {
    const motion::FeatureLayout& layout = a.model.layout;
    const size_t joints = static_cast<size_t>(layout.joints());
    PairResult pair;
    pair.from = a.stored.style;
    pair.to = b.stored.style;
    SB_ASSIGN_OR_RETURN(pair.fmd_untransferred,
                        frechet(a.source_dynamics, b.reference_dynamics, 2 * joints,
                                "FMD of untransferred sources"));
    SB_ASSIGN_OR_RETURN(pair.fmd_body_untransferred,
                        frechet(a.source_body, b.reference_body, 2 * (joints - 1),
                                "body FMD of untransferred sources"));
    // The centroids hold the J - 1 joints but the root; the pose error's mean counts the root's 0.
    pair.posture_shift_cm =
        100.0 *
        metrics::mean_point_distance(
            classifier.centroids.centroid(classifier.index_of(b.stored.style)),
            classifier.centroids.centroid(classifier.index_of(a.stored.style))) *
        static_cast<double>(joints - 1) / static_cast<double>(joints);
    const int64_t n = a.features.size(0);
    std::map<std::string, std::vector<at::Tensor>> transferred;
    std::map<std::string, double> cycle_total;
    std::map<std::string, double> seconds;
    std::vector<at::Tensor> latents;
    // Transfers invert to and decode from options.transfer.invert_time; the generated row
    // samples from pure noise on the whole grid.
    const diffusion::DdimGrid bridge = diffusion::transfer_grid(grid, options.transfer);
    torch::NoGradGuard no_grad;
    transferred[kSourceRow].push_back(a.features);
    for (int64_t begin = 0; begin < n; begin += options.batch) {
        const int64_t count = std::min<int64_t>(options.batch, n - begin);
        const at::Tensor features = a.features.narrow(0, begin, count);
        const at::Tensor condition = a.condition.narrow(0, begin, count);
        const std::vector<std::vector<int>> keys(a.keyframes.begin() + begin,
                                                 a.keyframes.begin() + begin + count);
        auto start = std::chrono::steady_clock::now();
        diffusion::StyleSampler source(a.view(), condition, bridge);
        diffusion::StyleSampler target(b.view(), condition, bridge, 0,
                                       options.transfer.path_guidance);
        const at::Tensor latent = diffusion::source_latent(
            source, features, bridge, options.transfer, static_cast<uint64_t>(begin));
        latents.push_back(latent);
        const double shared_inversion =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        // The sources restyled into the target's units: KMCG's measurement, and the restyled row.
        const auto measurement = diffusion::transfer_measurement(a.view(), b.view(), features,
                                                                 condition, keys, options.transfer);
        for (TransferMethod method : options.methods) {
            const std::string name = method_name(method);
            start = std::chrono::steady_clock::now();
            const auto kmcg = diffusion::kmcg_options(method, options.transfer);
            at::Tensor out;
            if (method == TransferMethod::kVanilla) {
                out = target.decode(latent);
            } else {
                out = target.decode(latent, &measurement, kmcg);
            }
            transferred[name].push_back(out);
            if (options.cycle) {
                SB_ASSIGN_OR_RETURN(const Posed posed, motion_positions(layout, out, condition));
                const auto& positions = posed.positions;
                const at::Tensor back_latent = diffusion::source_latent(
                    target, out, bridge, options.transfer, static_cast<uint64_t>(begin));
                at::Tensor back;
                if (method == TransferMethod::kVanilla) {
                    back = source.decode(back_latent);
                } else {
                    const auto back_measurement = diffusion::transfer_measurement(
                        b.view(), a.view(), out, condition,
                        keyframes_of(positions, layout, options.transfer), options.transfer);
                    back = source.decode(back_latent, &back_measurement, kmcg);
                }
                cycle_total[name] +=
                    cycle_l2(source.standardizer(), features, back) * static_cast<double>(count);
            }
            seconds[name] +=
                shared_inversion +
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            if (!torch::isfinite(out).all().item<bool>()) {
                return Status::internal(pair.from + " -> " + pair.to + " (" + name +
                                        "): non-finite transferred features");
            }
        }
        if (options.restyled) {
            // Every frame's measured channels (those of any keyframe; not the contact flags).
            const at::Tensor channels = measurement.mask.amax(1, /*keepdim=*/true) > 0;
            const at::Tensor model_features = torch::where(
                channels, measurement.values, target.standardizer().features_to_model(features));
            transferred[kRestyledRow].push_back(
                target.standardizer().features_to_raw(model_features));
        }
        if (options.generated) {
            // B's model sampled from fresh noise on the sources' paths: nothing of the source
            // motion but its condition. One seeded generator per batch: same seed, same rows.
            start = std::chrono::steady_clock::now();
            at::Generator generator = at::detail::createCPUGenerator(
                options.transfer.seed * 1'000'003ULL + static_cast<uint64_t>(begin) + 1);
            const at::Tensor noise = at::randn(features.sizes(), generator, features.options());
            diffusion::StyleSampler from_noise(b.view(), condition, grid, 0,
                                               options.transfer.path_guidance);
            transferred[kGeneratedRow].push_back(from_noise.decode(noise));
            seconds[kGeneratedRow] +=
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        }
    }
    for (const std::string& name : row_names(options)) {
        const at::Tensor out = torch::cat(transferred[name]);
        SB_ASSIGN_OR_RETURN(const Posed posed, motion_positions(layout, out, a.condition));
        const auto& positions = posed.positions;
        const MotionRows rows = metric_rows(posed, layout, options);
        MethodMetrics m;
        SB_ASSIGN_OR_RETURN(m.fmd_target, frechet(rows.dynamics, b.reference_dynamics, 2 * joints,
                                                  "FMD to target"));
        SB_ASSIGN_OR_RETURN(m.fmd_source, frechet(rows.dynamics, a.reference_dynamics, 2 * joints,
                                                  "FMD to source"));
        SB_ASSIGN_OR_RETURN(m.fmd_body_target, frechet(rows.body, b.reference_body,
                                                       2 * (joints - 1), "body FMD to target"));
        SB_ASSIGN_OR_RETURN(m.fmd_body_source, frechet(rows.body, a.reference_body,
                                                       2 * (joints - 1), "body FMD to source"));
        SB_ASSIGN_OR_RETURN(m.fpd, frechet(rows.poses, a.source_poses, 3 * joints, "FPD"));
        SB_ASSIGN_OR_RETURN(m.fpd_unpinned,
                            frechet(poses_at(positions, a.unpinned, layout),
                                    a.source_unpinned_poses, 3 * joints, "FPD (unpinned)"));
        m.cycle_l2 = options.cycle ? cycle_total[name] / static_cast<double>(n) : 0.0;
        m.foot_skating = rows.skating;
        const metrics::MeanDynamics dynamics = metrics::mean_dynamics(rows.dynamics, joints);
        m.mean_speed = dynamics.speed;
        m.mean_accel = dynamics.acceleration;
        m.pose_error_cm =
            100.0 * metrics::mean_point_distance(poses_at(positions, a.unpinned, layout),
                                                 a.source_unpinned_poses);
        m.pose_error_keyframes_cm =
            100.0 * metrics::mean_point_distance(poses_at(positions, a.keyframes, layout),
                                                 a.source_keyframe_poses);
        const size_t target_index = classifier.index_of(b.stored.style);
        int labelled_target = 0;
        for (const auto& posture : rows.postures) {
            labelled_target += classifier.centroids.classify(posture) == target_index;
        }
        m.target_share = rows.postures.empty() ? 0.0
                                               : static_cast<double>(labelled_target) /
                                                     static_cast<double>(rows.postures.size());
        m.seconds = seconds[name];
        pair.methods[name] = m;
        if (log) {
            char line[320];
            std::snprintf(line, sizeof line,
                          "%s -> %s %-10s FMD->target %.4f FMD->source %.4f FPD %.4f cycle %.4f "
                          "accel %.3f pose error %.2f cm (keyframes %.2f) target posture %.0f%% "
                          "(%.1f s)",
                          pair.from.c_str(), pair.to.c_str(), name.c_str(), m.fmd_target,
                          m.fmd_source, m.fpd, m.cycle_l2, m.mean_accel, m.pose_error_cm,
                          m.pose_error_keyframes_cm, 100.0 * m.target_share, m.seconds);
            log(line);
        }
    }
    pair.latent = latent_stats(torch::cat(latents));
    return pair;
}

// A style's model sampled from noise on its own sources' paths, scored against its references.
Status own_samples(const EvaluationOptions& options, const diffusion::DdimGrid& grid,
                   const StyleData& d, const PostureClassifier& classifier, StyleSummary& summary,
                   const std::function<void(const std::string&)>& log) {
    const motion::FeatureLayout& layout = d.model.layout;
    const size_t joints = static_cast<size_t>(layout.joints());
    const int64_t n = d.features.size(0);
    torch::NoGradGuard no_grad;
    std::vector<at::Tensor> samples;
    for (int64_t begin = 0; begin < n; begin += options.batch) {
        const int64_t count = std::min<int64_t>(options.batch, n - begin);
        const at::Tensor condition = d.condition.narrow(0, begin, count);
        // Not the generated row's stream: own samples and transfers stay independent.
        at::Generator generator = at::detail::createCPUGenerator(
            options.transfer.seed * 1'000'003ULL + static_cast<uint64_t>(begin) + 0x5EED);
        const at::Tensor noise =
            at::randn(d.features.narrow(0, begin, count).sizes(), generator, d.features.options());
        diffusion::StyleSampler sampler(d.view(), condition, grid);
        samples.push_back(sampler.decode(noise));
    }
    const at::Tensor out = torch::cat(samples);
    if (!torch::isfinite(out).all().item<bool>()) {
        return Status::internal(d.stored.style + ": non-finite own samples");
    }
    SB_ASSIGN_OR_RETURN(const Posed posed, motion_positions(layout, out, d.condition));
    const MotionRows rows = metric_rows(posed, layout, options);
    SB_ASSIGN_OR_RETURN(summary.own_fmd, frechet(rows.dynamics, d.reference_dynamics, 2 * joints,
                                                 "FMD of own samples"));
    SB_ASSIGN_OR_RETURN(summary.own_body_fmd, frechet(rows.body, d.reference_body, 2 * (joints - 1),
                                                      "body FMD of own samples"));
    const metrics::MeanDynamics dynamics = metrics::mean_dynamics(rows.dynamics, joints);
    summary.own_mean_speed = dynamics.speed;
    summary.own_mean_accel = dynamics.acceleration;
    const size_t own = classifier.index_of(d.stored.style);
    int labelled = 0;
    for (const auto& posture : rows.postures) {
        labelled += classifier.centroids.classify(posture) == own;
    }
    summary.own_share = rows.postures.empty() ? 0.0
                                              : static_cast<double>(labelled) /
                                                    static_cast<double>(rows.postures.size());
    summary.has_own = true;
    if (log) {
        char line[256];
        std::snprintf(line, sizeof line,
                      "%s own samples: FMD %.4f (real %.4f) accel %.3f (real %.3f) posture %.0f%%",
                      d.stored.style.c_str(), summary.own_fmd, summary.fmd_real,
                      summary.own_mean_accel, summary.mean_accel, 100.0 * summary.own_share);
        log(line);
    }
    return {};
}

// The memorization audit of a style's model (site_trainer audit) on audit_root/<style>/{train,
// held}.
Status style_audit(const EvaluationOptions& options, const StyleData& d, StyleSummary& summary,
                   const std::function<void(const std::string&)>& log) {
    std::error_code ec;
    if (!std::filesystem::is_directory(options.audit_root / d.stored.style / "train", ec)) {
        if (log) log(d.stored.style + ": no audit data in " + options.audit_root.string());
        return {};
    }
    site::AuditOptions audit;
    audit.model_dir = d.stored.dir;
    audit.base_dir = d.model.base_dir;
    audit.training_dir = options.audit_root / d.stored.style / "train";
    audit.holdout_dir = options.audit_root / d.stored.style / "held";
    audit.seed = options.transfer.seed;
    auto report = site::run_audit(audit, log);
    if (!report.ok()) return report.status().with_prefix("audit of '" + d.stored.style + "'");
    summary.has_audit = true;
    summary.audit_auc = report->record.auc;
    summary.audit_auc_low = report->record.auc_low;
    summary.audit_auc_high = report->record.auc_high;
    summary.audit_tpr = report->record.tpr;
    summary.audit_flagged_share = static_cast<double>(report->record.nn_flagged) /
                                  static_cast<double>(report->record.samples);
    summary.audit_verdict = report->record.verdict;
    return {};
}

PostureClassifier make_classifier(const std::vector<StyleData>& data) {
    PostureClassifier classifier;
    std::vector<std::vector<std::vector<double>>> samples;
    for (const StyleData& d : data) {
        classifier.styles.push_back(d.stored.style);
        samples.push_back(d.reference_postures);
    }
    classifier.centroids = metrics::NearestCentroid(std::move(samples));
    return classifier;
}

}  // namespace

LatentStats latent_stats(const at::Tensor& latents) {
    TORCH_CHECK(latents.dim() == 3 && latents.size(1) >= 2, "latent_stats: expected [N, T, F] ",
                "with T >= 2, got ", latents.sizes());
    const at::Tensor z = latents.to(torch::kDouble);
    const int64_t features = z.size(2);
    const at::Tensor flat = z.reshape({-1, features});  // [N*T, F]
    const at::Tensor mean = flat.mean(0);               // [F]
    const at::Tensor var = flat.var(0, /*unbiased=*/false);
    const at::Tensor centred = z - mean;
    // lag-1 autocorrelation over frames, pooled over clips: E[z_t z_{t+1}] / var.
    const at::Tensor lag =
        (centred.slice(1, 1) * centred.slice(1, 0, -1)).mean(std::vector<int64_t>{0, 1});
    const at::Tensor lag1 = lag / var.clamp_min(1e-12);
    LatentStats stats;
    stats.mean_abs_mean = mean.abs().mean().item<double>();
    stats.rms_std = var.mean().sqrt().item<double>();
    const at::Tensor std = var.sqrt();
    stats.max_std = std.max().item<double>();
    stats.max_std_channel = static_cast<int>(std.argmax().item<int64_t>());
    stats.mean_lag1 = lag1.mean().item<double>();
    stats.max_lag1 = lag1.max().item<double>();
    return stats;
}

Status EvaluationOptions::validate() const {
    if (data_root.empty()) return Status::invalid_argument("--data ROOT is required");
    if (store.empty()) return Status::invalid_argument("--store DIR is required");
    if (methods.empty()) return Status::invalid_argument("no method to evaluate");
    if (sources < 2 || references < 2) {
        return Status::invalid_argument(
            "--sources and --references must be at least 2 (a "
            "covariance needs two samples)");
    }
    if (batch < 1) return Status::invalid_argument("--batch must be at least 1");
    if (!(fpd_poses > 0.0)) return Status::invalid_argument("--fpd-poses must be positive");
    for (int steps : steps_sweep) {
        if (steps < 1 || steps > 1000) {
            return Status::invalid_argument("--steps-sweep: " + std::to_string(steps) +
                                            " steps outside [1, 1000]");
        }
    }
    return transfer.validate();
}

Result<EvaluationResult> evaluate(const EvaluationOptions& options,
                                  const std::function<void(const std::string&)>& log) {
    SB_RETURN_IF_ERROR(options.validate());
    EvaluationResult result;
    result.options = options;
    std::vector<std::string> styles = options.styles;
    if (styles.empty()) {
        SB_ASSIGN_OR_RETURN(auto models, coord::list_models(options.store));
        std::set<std::string> names;
        for (const auto& m : models) {
            std::error_code ec;
            if (std::filesystem::is_directory(options.data_root / m.style, ec))
                names.insert(m.style);
        }
        styles.assign(names.begin(), names.end());
    }
    if (styles.size() < 2) {
        return Status::invalid_argument("fewer than 2 styles with both held-out data in " +
                                        options.data_root.string() + " and a model in " +
                                        options.store.string() + ": nothing to bridge");
    }
    std::vector<StyleData> data;
    for (const std::string& style : styles) {
        if (log) log("loading " + style);
        SB_ASSIGN_OR_RETURN(StyleData d, load_style(options, style));
        data.push_back(std::move(d));
    }
    const auto& first = data.front();
    result.frames = static_cast<int>(first.model.manifest.architecture.frames);
    result.fps = first.model.layout.fps;
    const size_t joints = static_cast<size_t>(first.model.layout.joints());
    for (const StyleData& d : data) {
        SB_RETURN_IF_ERROR(diffusion::check_bridgeable(first.view(), d.view()));
        if (d.model.manifest.architecture.frames != result.frames) {
            return Status::invalid_argument("models of different clip lengths (" +
                                            std::to_string(result.frames) + " and " +
                                            std::to_string(d.model.manifest.architecture.frames) +
                                            " frames): the protocol compares clips of one length");
        }
        StyleSummary s;
        s.style = d.stored.style;
        s.version = d.stored.version;
        s.training_clips = d.model.manifest.training.clips;
        s.clips = d.clips_available;
        s.sources = options.sources;
        s.references = options.references;
        SB_ASSIGN_OR_RETURN(s.fmd_real, frechet(d.source_dynamics, d.reference_dynamics, 2 * joints,
                                                "FMD real vs real"));
        SB_ASSIGN_OR_RETURN(s.fmd_body_real, frechet(d.source_body, d.reference_body,
                                                     2 * (joints - 1), "body FMD real vs real"));
        s.foot_skating = d.source_skating;
        const metrics::MeanDynamics dynamics = metrics::mean_dynamics(d.reference_dynamics, joints);
        s.mean_speed = dynamics.speed;
        s.mean_accel = dynamics.acceleration;
        result.styles.push_back(s);
    }
    const PostureClassifier classifier = make_classifier(data);
    for (size_t s = 0; s < data.size(); ++s) {
        result.styles[s].posture_loo = classifier.centroids.leave_one_out_accuracy(s);
        const model::Manifest& m = data[s].model.manifest;
        result.styles[s].kind = std::string(model::model_kind_name(m.kind));
        if (m.adapter) {
            result.styles[s].base = m.adapter->base;
            result.styles[s].init_style = m.adapter->init_style;
        }
    }
    const diffusion::CosineSchedule schedule;
    SB_ASSIGN_OR_RETURN(auto grid,
                        diffusion::make_ddim_grid(schedule.alpha_bars(), options.transfer.steps));
    if (options.own) {
        for (size_t s = 0; s < data.size(); ++s) {
            SB_RETURN_IF_ERROR(
                own_samples(options, grid, data[s], classifier, result.styles[s], log));
        }
    }
    if (!options.audit_root.empty()) {
        for (size_t s = 0; s < data.size(); ++s) {
            SB_RETURN_IF_ERROR(style_audit(options, data[s], result.styles[s], log));
        }
    }
    for (const StyleData& a : data) {
        for (const StyleData& b : data) {
            if (&a == &b) continue;
            SB_ASSIGN_OR_RETURN(PairResult pair,
                                evaluate_pair(options, grid, a, b, classifier, log));
            result.pairs.push_back(std::move(pair));
        }
    }
    for (StyleSummary& s : result.styles) {
        for (const PairResult& p : result.pairs) {
            if (p.from == s.style) {
                s.latent = p.latent;
                break;
            }
        }
    }
    for (int steps : options.steps_sweep) {
        EvaluationOptions at_steps = options;
        at_steps.transfer.steps = steps;
        at_steps.cycle = false;
        at_steps.generated = false;
        at_steps.restyled = false;
        SB_ASSIGN_OR_RETURN(auto sweep_grid,
                            diffusion::make_ddim_grid(schedule.alpha_bars(), steps));
        std::vector<PairResult> sweep_pairs;
        for (const StyleData& a : data) {
            for (const StyleData& b : data) {
                if (&a == &b) continue;
                if (log) log("steps sweep: " + std::to_string(steps) + " steps");
                SB_ASSIGN_OR_RETURN(PairResult pair,
                                    evaluate_pair(at_steps, sweep_grid, a, b, classifier, log));
                sweep_pairs.push_back(std::move(pair));
            }
        }
        for (TransferMethod method : options.methods) {
            SweepRow row;
            row.steps = steps;
            row.method = method_name(method);
            for (const PairResult& p : sweep_pairs) {
                const MethodMetrics& m = p.methods.at(row.method);
                row.pair_fmd.push_back(m.fmd_target);
                row.pair_accel.push_back(m.mean_accel);
                row.fmd_target += m.fmd_target / static_cast<double>(sweep_pairs.size());
                row.mean_accel += m.mean_accel / static_cast<double>(sweep_pairs.size());
            }
            result.sweep.push_back(std::move(row));
        }
    }
    for (const std::string& name : row_names(options)) {
        MethodMetrics mean;
        for (const PairResult& p : result.pairs) {
            const MethodMetrics& m = p.methods.at(name);
            mean.fmd_target += m.fmd_target;
            mean.fmd_source += m.fmd_source;
            mean.fmd_body_target += m.fmd_body_target;
            mean.fmd_body_source += m.fmd_body_source;
            mean.fpd += m.fpd;
            mean.fpd_unpinned += m.fpd_unpinned;
            mean.cycle_l2 += m.cycle_l2;
            mean.foot_skating += m.foot_skating;
            mean.mean_speed += m.mean_speed;
            mean.mean_accel += m.mean_accel;
            mean.pose_error_cm += m.pose_error_cm;
            mean.pose_error_keyframes_cm += m.pose_error_keyframes_cm;
            mean.target_share += m.target_share;
            mean.seconds += m.seconds;
        }
        const double k = static_cast<double>(result.pairs.size());
        mean.fmd_target /= k;
        mean.fmd_source /= k;
        mean.fmd_body_target /= k;
        mean.fmd_body_source /= k;
        mean.fpd /= k;
        mean.fpd_unpinned /= k;
        mean.cycle_l2 /= k;
        mean.foot_skating /= k;
        mean.mean_speed /= k;
        mean.mean_accel /= k;
        mean.pose_error_cm /= k;
        mean.pose_error_keyframes_cm /= k;
        mean.target_share /= k;
        mean.seconds /= k;
        result.mean[name] = mean;
    }
    return result;
}

namespace {

json::Value metrics_json(const MethodMetrics& m, int frames) {
    json::Object o;
    o["fmd_target"] = m.fmd_target;
    o["fmd_source"] = m.fmd_source;
    o["fmd_body_target"] = m.fmd_body_target;
    o["fmd_body_source"] = m.fmd_body_source;
    o["fpd"] = m.fpd;
    o["fpd_unpinned"] = m.fpd_unpinned;
    o["cycle_l2"] = m.cycle_l2;
    o["cycle_l2_per_frame"] = m.cycle_l2 / frames;
    o["foot_skating_m_per_s"] = m.foot_skating;
    o["mean_joint_speed_m_per_s"] = m.mean_speed;
    o["mean_joint_accel_m_per_s2"] = m.mean_accel;
    o["pose_error_cm"] = m.pose_error_cm;
    o["pose_error_keyframes_cm"] = m.pose_error_keyframes_cm;
    o["target_posture_share"] = m.target_share;
    o["seconds"] = m.seconds;
    return o;
}

json::Value latent_json(const LatentStats& l) {
    json::Object o;
    o["mean_abs_mean"] = l.mean_abs_mean;
    o["rms_std"] = l.rms_std;
    o["max_std"] = l.max_std;
    o["max_std_channel"] = l.max_std_channel;
    o["mean_lag1_autocorrelation"] = l.mean_lag1;
    o["max_lag1_autocorrelation"] = l.max_lag1;
    return o;
}

std::string fixed(double v, int width = 9, int precision = 4) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%*.*f", width, precision, v);
    return buf;
}

}  // namespace

json::Value to_json(const EvaluationResult& r) {
    const EvaluationOptions& o = r.options;
    json::Object protocol;
    protocol["data_root"] = o.data_root.string();
    protocol["store"] = o.store.string();
    protocol["clip_frames"] = r.frames;
    protocol["fps"] = r.fps;
    protocol["clips"] =
        "non-overlapping, in file order; first `sources` per style are the "
        "transfer inputs, the next `references` the style's real reference set";
    protocol["sources"] = o.sources;
    protocol["references"] = o.references;
    protocol["steps"] = o.transfer.steps;
    protocol["keyframes_per_150_frames"] = o.transfer.keyframes;
    protocol["keyframe_min_gap"] = o.transfer.min_gap;
    protocol["alpha"] = o.transfer.alpha;
    protocol["blend_frames"] = o.transfer.blend_frames;
    protocol["keyframe_restyle"] = o.transfer.keyframe_restyle;
    protocol["content"] = o.transfer.content;
    protocol["measurement_noise"] =
        std::string(diffusion::measurement_noise_name(o.transfer.measurement_noise));
    protocol["seed"] = static_cast<int64_t>(o.transfer.seed);
    protocol["renoise_time"] = o.transfer.renoise_time;
    protocol["invert_time"] = o.transfer.invert_time;
    protocol["path_guidance"] = o.transfer.path_guidance;
    protocol["fpd_poses_per_150_frames"] = o.fpd_poses;
    protocol["cycle"] = o.cycle;
    protocol["generated"] = o.generated;
    protocol["restyled"] = o.restyled;
    protocol["own"] = o.own;
    json::Array sweep_steps;
    for (int steps : o.steps_sweep) sweep_steps.push_back(steps);
    protocol["steps_sweep"] = sweep_steps;
    protocol["posture_classifier"] =
        "nearest centroid of each clip's mean body-frame pose (joints minus the root, heading "
        "removed) among the evaluated styles' reference clips; target_posture_share is the "
        "share of a row's motions labelled the target style";
    protocol["pose_error_cm"] =
        "paired hip-centred joint distance between each transfer and its source at the "
        "source's salient frames away from KMCG's keyframes, mean over joints and frames";
    protocol["posture_shift_cm"] =
        "per pair, the mean joint distance (root included at 0) between the source's and the "
        "target's reference centroids of the posture classifier: the pose error of a transfer "
        "that changed nothing but the mean posture to the target's";
    protocol["latent"] =
        "per feature channel over the source model's inverted sources: mean, standard "
        "deviation, lag-1 autocorrelation over frames (white N(0, I): 0, 1, 0)";
    protocol["fmd"] =
        "Frechet distance of per-frame joint speed and acceleration magnitudes "
        "(FK, metres, m/s, m/s^2) of transferred motions vs the reference clips of "
        "the target (fmd_target) or source (fmd_source) style";
    protocol["fpd"] =
        "Frechet distance of hip-centred joint positions at salient frames (local "
        "maxima of summed joint acceleration, detected on each motion itself) of "
        "transferred motions vs their sources; the quality bar uses this FPD";
    protocol["fpd_unpinned"] =
        "the same at each source's salient frames (twice as many, half the "
        "gap) more than half a keyframe gap from every KMCG keyframe, on "
        "both sides: content KMCG did not pin";
    protocol["cycle_l2"] =
        "mean per-frame L2 over the source model's standardized features, "
        "source -> target -> source with the same method";
    json::Array styles;
    for (const auto& s : r.styles) {
        json::Object so;
        so["style"] = s.style;
        so["version"] = s.version;
        so["training_clips"] = s.training_clips;
        so["heldout_clips"] = s.clips;
        so["sources"] = s.sources;
        so["references"] = s.references;
        so["fmd_real_sources_vs_references"] = s.fmd_real;
        so["fmd_body_real_sources_vs_references"] = s.fmd_body_real;
        so["foot_skating_m_per_s"] = s.foot_skating;
        so["mean_joint_speed_m_per_s"] = s.mean_speed;
        so["mean_joint_accel_m_per_s2"] = s.mean_accel;
        so["posture_leave_one_out_accuracy"] = s.posture_loo;
        so["kind"] = s.kind;
        if (!s.base.empty()) {
            so["base"] = s.base;
            so["init_style"] = s.init_style;
        }
        if (s.has_audit) {
            json::Object audit;
            audit["auc"] = s.audit_auc;
            audit["auc_low"] = s.audit_auc_low;
            audit["auc_high"] = s.audit_auc_high;
            audit["tpr_at_1pct_fpr"] = s.audit_tpr;
            audit["flagged_share"] = s.audit_flagged_share;
            audit["verdict"] = s.audit_verdict;
            so["audit"] = audit;
        }
        if (s.has_own) {
            json::Object own;
            own["fmd_to_references"] = s.own_fmd;
            own["fmd_body_to_references"] = s.own_body_fmd;
            own["own_posture_share"] = s.own_share;
            own["mean_joint_speed_m_per_s"] = s.own_mean_speed;
            own["mean_joint_accel_m_per_s2"] = s.own_mean_accel;
            so["own_samples"] = own;
        }
        so["latent"] = latent_json(s.latent);
        styles.push_back(so);
    }
    json::Array pairs;
    for (const auto& p : r.pairs) {
        json::Object po;
        po["from"] = p.from;
        po["to"] = p.to;
        po["fmd_untransferred"] = p.fmd_untransferred;
        po["fmd_body_untransferred"] = p.fmd_body_untransferred;
        po["posture_shift_cm"] = p.posture_shift_cm;
        po["latent"] = latent_json(p.latent);
        json::Object methods;
        for (const auto& [name, m] : p.methods) methods[name] = metrics_json(m, r.frames);
        po["methods"] = methods;
        pairs.push_back(po);
    }
    json::Object mean;
    for (const auto& [name, m] : r.mean) mean[name] = metrics_json(m, r.frames);
    json::Array sweep;
    for (const SweepRow& row : r.sweep) {
        json::Object so;
        so["steps"] = row.steps;
        so["method"] = row.method;
        so["fmd_target"] = row.fmd_target;
        so["mean_joint_accel_m_per_s2"] = row.mean_accel;
        json::Array fmd, accel;
        for (double v : row.pair_fmd) fmd.push_back(v);
        for (double v : row.pair_accel) accel.push_back(v);
        so["pair_fmd_target"] = fmd;
        so["pair_mean_joint_accel_m_per_s2"] = accel;
        sweep.push_back(so);
    }
    json::Object root;
    root["protocol"] = protocol;
    root["styles"] = styles;
    root["pairs"] = pairs;
    root["mean"] = mean;
    root["steps_sweep"] = sweep;
    return root;
}

namespace {

const StyleSummary* style_summary(const EvaluationResult& r, const std::string& style) {
    for (const auto& s : r.styles) {
        if (s.style == style) return &s;
    }
    return nullptr;
}

}  // namespace

std::string format_checks(const EvaluationResult& r) {
    std::ostringstream out;
    auto verdict = [](bool ok) { return ok ? "PASS" : "FAIL"; };
    const size_t n = r.pairs.size();
    out << "\nChecks (per ordered pair unless said; limits in brackets)\n";
    for (const auto& method : {std::string("vanilla"), std::string("kmcg")}) {
        if (r.mean.count(method) == 0) continue;
        int accel_ok = 0, fmd_ok = 0;
        double worst_accel = 0.0, worst_fmd = 0.0;
        for (const auto& p : r.pairs) {
            const MethodMetrics& m = p.methods.at(method);
            const StyleSummary* from = style_summary(r, p.from);
            const StyleSummary* to = style_summary(r, p.to);
            const double real = std::max(from->mean_accel, to->mean_accel);
            const double accel_ratio = real > 0 ? m.mean_accel / real : 0.0;
            const double fmd_ratio =
                p.fmd_untransferred > 0 ? m.fmd_target / p.fmd_untransferred : 0.0;
            accel_ok += accel_ratio <= 1.25;
            fmd_ok += fmd_ratio <= 3.0;
            worst_accel = std::max(worst_accel, accel_ratio);
            worst_fmd = std::max(worst_fmd, fmd_ratio);
        }
        const MethodMetrics& mean = r.mean.at(method);
        out << "  " << method << ": acceleration / max(source, target real) (<= 1.25): " << accel_ok
            << "/" << n << " pairs, worst " << fixed(worst_accel, 0, 2) << ": "
            << verdict(accel_ok == static_cast<int>(n)) << "\n"
            << "  " << method << ": FMD->target / untransferred source's (<= 3): " << fmd_ok << "/"
            << n << " pairs, worst " << fixed(worst_fmd, 0, 2) << ": "
            << verdict(fmd_ok == static_cast<int>(n)) << "\n"
            << "  " << method << ": posture labelled the target (>= 90 %, all transfers): "
            << fixed(100.0 * mean.target_share, 0, 1) << " %: " << verdict(mean.target_share >= 0.9)
            << "\n";
        const SweepRow* at20 = nullptr;
        const SweepRow* at100 = nullptr;
        for (const SweepRow& row : r.sweep) {
            if (row.method != method) continue;
            if (row.steps == 20) at20 = &row;
            if (row.steps == 100) at100 = &row;
        }
        if (at20 != nullptr && at100 != nullptr) {
            int rising = 0;
            for (size_t k = 0; k < at20->pair_fmd.size(); ++k) {
                rising += at100->pair_fmd[k] > 1.2 * at20->pair_fmd[k];
            }
            out << "  " << method << ": FMD at 100 steps / at 20 (<= 1.2): mean "
                << fixed(at100->fmd_target / at20->fmd_target, 0, 2) << ", pairs above " << rising
                << "/" << at20->pair_fmd.size() << ": " << verdict(rising == 0) << "\n";
        }
    }
    if (r.mean.count("vanilla") != 0 && r.mean.count("kmcg") != 0) {
        const MethodMetrics& v = r.mean.at("vanilla");
        const MethodMetrics& k = r.mean.at("kmcg");
        out << "  KMCG pose error at unpinned salient frames / vanilla's (<= 0.85): "
            << fixed(k.pose_error_cm / v.pose_error_cm, 0, 3) << " ("
            << fixed(k.pose_error_cm, 0, 2) << " vs " << fixed(v.pose_error_cm, 0, 2)
            << " cm): " << verdict(k.pose_error_cm <= 0.85 * v.pose_error_cm) << "\n"
            << "  KMCG acceleration / vanilla's (<= 1.10): "
            << fixed(k.mean_accel / v.mean_accel, 0, 3) << ": "
            << verdict(k.mean_accel <= 1.1 * v.mean_accel) << "\n"
            << "  KMCG FPD / vanilla FPD (information): " << fixed(k.fpd / v.fpd, 0, 3)
            << "; unpinned " << fixed(k.fpd_unpinned / v.fpd_unpinned, 0, 3) << "\n";
        double shift = 0.0;
        for (const auto& p : r.pairs) shift += p.posture_shift_cm;
        if (!r.pairs.empty()) shift /= static_cast<double>(r.pairs.size());
        out << "  pose error of a change of nothing but the mean posture to the target's "
               "(information): "
            << fixed(shift, 0, 2) << " cm, mean over pairs\n";
    }
    return out.str();
}

std::string format_report(const EvaluationResult& r) {
    const EvaluationOptions& o = r.options;
    std::ostringstream out;
    out << "Protocol\n"
        << "  held-out data " << o.data_root.string() << ", models " << o.store.string() << "\n"
        << "  clips of " << r.frames << " frames at " << r.fps
        << " fps, non-overlapping, in file order; per style the first " << o.sources
        << " are transfer sources, the next " << o.references << " the real reference set\n"
        << "  DDIM " << o.transfer.steps << " steps (one grid both ways); KMCG "
        << o.transfer.keyframes << " keyframes / 150 frames, gap " << o.transfer.min_gap
        << ", alpha " << o.transfer.alpha << ", blend " << o.transfer.blend_frames << " frames, "
        << "keyframe restyle " << o.transfer.keyframe_restyle << ", content " << o.transfer.content
        << ", " << diffusion::measurement_noise_name(o.transfer.measurement_noise)
        << " measurement noise, seed " << o.transfer.seed
        << ", renoise to t = " << o.transfer.renoise_time
        << ", inverted to t = " << o.transfer.invert_time << ", path guidance "
        << o.transfer.path_guidance << "\n"
        << "  FMD: per-frame joint speed + acceleration magnitudes (FK, metres) vs references of "
           "the target (or source) style\n"
        << "  body FMD: the same on body-frame positions (joints minus the root, heading removed): "
           "without the path, whose speed and turns the transfer keeps from its source\n"
        << "  FPD: hip-centred poses at " << o.fpd_poses
        << " salient frames / 150 (acceleration maxima, detected on each motion) vs the "
           "transfer's own sources; FPD unpinned: at the sources' salient frames away from KMCG's "
           "keyframes (half a gap or more), same frames on both sides\n"
        << "  cycle: source -> target -> source by the same method, mean per-frame L2 of the "
           "source model's standardized features"
        << (o.cycle ? "" : " (not run)") << "\n"
        << (o.generated ? "  generated: the target model sampled from noise on each source's path "
                          "(no inversion, no keyframes): what the path alone gives\n"
                        : "")
        << (o.restyled ? "  restyled: every source frame restyled as KMCG's measurement is "
                         "(keyframe restyle), no diffusion: what keeping all of the source's "
                         "content in the target's statistics would score\n"
                       : "")
        << "\n";
    out << "Styles (speed, accel: mean joint speed and acceleration of the references)\n"
           "  style        version  train clips  held-out clips  FMD real/real  body FMD  "
           "foot skating (m/s)  speed (m/s)  accel (m/s^2)\n";
    for (const auto& s : r.styles) {
        char line[240];
        std::snprintf(line, sizeof line,
                      "  %-12s %7lld  %11lld  %14d  %13.4f  %8.4f  %18.4f  %11.3f  %13.3f\n",
                      s.style.c_str(), static_cast<long long>(s.version),
                      static_cast<long long>(s.training_clips), s.clips, s.fmd_real,
                      s.fmd_body_real, s.foot_skating, s.mean_speed, s.mean_accel);
        out << line;
    }
    if (!r.styles.empty() && r.styles.front().has_own) {
        out << "\nOwn samples (each model sampled from noise on its style's source paths, "
               "conditioned on the path alone, scored against its references)\n"
               "  style        kind     base / started from        FMD   (real/real)  body FMD  "
               "posture own  accel (real)\n";
        for (const auto& s : r.styles) {
            char line[320];
            const std::string origin = s.base.empty() ? "-" : s.base + " / " + s.init_style;
            std::snprintf(line, sizeof line,
                          "  %-12s %-8s %-24s %8.3f  (%8.3f)  %8.3f  %9.1f %%  %.3f (%.3f)\n",
                          s.style.c_str(), s.kind.c_str(), origin.c_str(), s.own_fmd, s.fmd_real,
                          s.own_body_fmd, 100.0 * s.own_share, s.own_mean_accel, s.mean_accel);
            out << line;
        }
    }
    if (std::any_of(r.styles.begin(), r.styles.end(),
                    [](const StyleSummary& s) { return s.has_audit; })) {
        out << "\nMemorization audit (site_trainer audit on " << r.options.audit_root.string()
            << "/<style>/{train,held}): membership AUC [95 % interval over files], TPR at 1 % "
               "FPR, samples flagged as copies\n";
        for (const auto& s : r.styles) {
            if (!s.has_audit) continue;
            char line[240];
            std::snprintf(line, sizeof line,
                          "  %-12s AUC %.3f [%.3f, %.3f]  TPR %.3f  flagged %4.1f %%  %s\n",
                          s.style.c_str(), s.audit_auc, s.audit_auc_low, s.audit_auc_high,
                          s.audit_tpr, 100.0 * s.audit_flagged_share, s.audit_verdict.c_str());
            out << line;
        }
    }
    out << "\nPosture classifier (path-free nearest centroid), leave-one-out accuracy on the "
           "references\n";
    for (const auto& s : r.styles) {
        out << "  " << s.style << std::string(12 - std::min<size_t>(12, s.style.size()), ' ')
            << fixed(100.0 * s.posture_loo, 6, 1) << " %\n";
    }
    out << "\nInverted latents of each style's sources with its own model at t = "
        << r.options.transfer.invert_time
        << ", per channel (at t = 999 white N(0, I): |mean| 0, std 1, lag-1 0; below, the "
           "motion's own share is still in it)\n"
           "  style        |mean|   rms std   max std (channel)   mean lag-1   max lag-1\n";
    for (const auto& s : r.styles) {
        char line[200];
        std::snprintf(line, sizeof line, "  %-12s %6.3f  %8.3f  %8.3f (%4d)  %11.3f  %10.3f\n",
                      s.style.c_str(), s.latent.mean_abs_mean, s.latent.rms_std, s.latent.max_std,
                      s.latent.max_std_channel, s.latent.mean_lag1, s.latent.max_lag1);
        out << line;
    }
    out << "\nTable 1: cycle consistency (mean over " << r.pairs.size() << " ordered pairs)\n";
    if (o.cycle) {
        out << "  method        cycle L2   L2 / frames\n";
        for (const auto& [name, m] : r.mean) {
            if (name == kGeneratedRow || name == kSourceRow || name == kRestyledRow) {
                continue;  // nothing bridged back
            }
            out << "  " << name << std::string(12 - std::min<size_t>(12, name.size()), ' ')
                << fixed(m.cycle_l2, 10) << fixed(m.cycle_l2 / r.frames, 14, 6) << "\n";
        }
    } else {
        out << "  not run (--no-cycle)\n";
    }
    out << "\nTable 2: content preservation (FPD) and transfer strength (FMD), mean over pairs\n"
        << "  method             FPD  FPD unpinned   FMD->target   FMD->source  body->target"
           "  body->source  foot skating   accel  pose err cm  target posture  s/pair\n";
    for (const auto& [name, m] : r.mean) {
        out << "  " << name << std::string(12 - std::min<size_t>(12, name.size()), ' ')
            << fixed(m.fpd, 10) << fixed(m.fpd_unpinned, 14) << fixed(m.fmd_target, 14, 2)
            << fixed(m.fmd_source, 14, 2) << fixed(m.fmd_body_target, 14, 2)
            << fixed(m.fmd_body_source, 14, 2) << fixed(m.foot_skating, 14)
            << fixed(m.mean_accel, 8, 3) << fixed(m.pose_error_cm, 13, 2)
            << fixed(100.0 * m.target_share, 14, 1) << " %" << fixed(m.seconds, 7, 1) << "\n";
    }
    if (!r.sweep.empty()) {
        out << "\nSteps sweep: FMD to the target and mean joint acceleration (m/s^2), mean over "
               "pairs (per pair FMD in brackets)\n";
        for (const SweepRow& row : r.sweep) {
            char line[120];
            std::snprintf(line, sizeof line, "  %4d steps  %-10s FMD %10.2f  accel %6.3f  [",
                          row.steps, row.method.c_str(), row.fmd_target, row.mean_accel);
            out << line;
            for (size_t k = 0; k < row.pair_fmd.size(); ++k) {
                out << (k ? " " : "") << fixed(row.pair_fmd[k], 0, 1);
            }
            out << "]\n";
        }
    }
    out << "\nPer pair: FMD (world, body) of the transferred motions to the TARGET and to the "
           "SOURCE style; mean joint speed (m/s) and acceleration (m/s^2)\n";
    for (const auto& p : r.pairs) {
        out << "  " << p.from << " -> " << p.to << " (untransferred FMD->target "
            << fixed(p.fmd_untransferred, 0, 2) << ", body "
            << fixed(p.fmd_body_untransferred, 0, 2) << "; posture shift "
            << fixed(p.posture_shift_cm, 0, 2) << " cm)\n";
        for (const auto& [name, m] : p.methods) {
            auto closer = [](double t, double s) { return t < s ? "target" : "SOURCE"; };
            char line[320];
            std::snprintf(line, sizeof line,
                          "    %-10s FMD %9.2f / %9.2f %s  body %8.2f / %8.2f %s  FPD %6.4f  "
                          "unpinned %6.4f  speed %5.3f  accel %6.3f  pose err %5.2f cm  "
                          "target posture %3.0f %%\n",
                          name.c_str(), m.fmd_target, m.fmd_source,
                          closer(m.fmd_target, m.fmd_source), m.fmd_body_target, m.fmd_body_source,
                          closer(m.fmd_body_target, m.fmd_body_source), m.fpd, m.fpd_unpinned,
                          m.mean_speed, m.mean_accel, m.pose_error_cm, 100.0 * m.target_share);
            out << line;
        }
    }
    out << format_checks(r);
    return out.str();
}

}  // namespace sb::eval
