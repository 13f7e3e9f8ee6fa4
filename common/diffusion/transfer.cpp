#include "common/diffusion/transfer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>

#include "common/diffusion/keyframes.h"
#include "common/diffusion/schedule.h"
#include "common/util/transfer_limits.h"

namespace sb::diffusion {

std::string_view transfer_method_name(TransferMethod method) {
    switch (method) {
        case TransferMethod::kVanilla:
            return "vanilla";
        case TransferMethod::kProjection:
            return "projection";
        case TransferMethod::kKmcg:
            return "kmcg";
    }
    return "unknown";
}

Result<TransferMethod> parse_transfer_method(std::string_view name) {
    for (auto method :
         {TransferMethod::kVanilla, TransferMethod::kProjection, TransferMethod::kKmcg}) {
        if (name == transfer_method_name(method)) return method;
    }
    return Status::invalid_argument("transfer method '" + std::string(name) +
                                    "' is not one of vanilla, projection, kmcg");
}

std::string_view measurement_noise_name(MeasurementNoise noise) {
    return noise == MeasurementNoise::kFresh ? "fresh" : "predicted";
}

Result<MeasurementNoise> parse_measurement_noise(std::string_view name) {
    for (auto noise : {MeasurementNoise::kFresh, MeasurementNoise::kPredicted}) {
        if (name == measurement_noise_name(noise)) return noise;
    }
    return Status::invalid_argument("measurement noise '" + std::string(name) +
                                    "' is not one of fresh, predicted");
}

KmcgOptions kmcg_options(TransferMethod method, const TransferOptions& options) {
    KmcgOptions kmcg;
    kmcg.gradient = method == TransferMethod::kKmcg;
    kmcg.project = method != TransferMethod::kVanilla;
    // The gradient step is taken at every decoding step, so a fixed per-step alpha would add up
    // to twice the correction at 100 steps as at 50 (on real walks it made KMCG's FMD rise with
    // the step count for one pair): alpha is the step at kAlphaReferenceSteps, scaled per step.
    kmcg.alpha = options.alpha * kAlphaReferenceSteps / static_cast<double>(options.steps);
    kmcg.blend_frames = options.blend_frames;
    kmcg.noise = options.measurement_noise;
    kmcg.seed = options.seed;
    kmcg.content = method == TransferMethod::kVanilla ? 0.0 : options.content;
    return kmcg;
}

DdimGrid transfer_grid(const DdimGrid& full, const TransferOptions& options) {
    return truncated_grid(full, std::max(1, grid_level_at_or_below(full, options.invert_time)));
}

int renoise_level(const DdimGrid& grid, const TransferOptions& options) {
    return options.renoise_time > 0 ? grid_level_at_or_below(grid, options.renoise_time) : 0;
}

at::Tensor source_latent(StyleSampler& source, const at::Tensor& features_raw, const DdimGrid& grid,
                         const TransferOptions& options, uint64_t stream,
                         const StepObserver& observer) {
    const int level = renoise_level(grid, options);
    if (level == 0) return source.invert(features_raw, observer);
    at::Generator generator =
        at::detail::createCPUGenerator(options.seed * 0x9E3779B97F4A7C15ULL + stream * 2 + 1);
    const at::Tensor noise = at::randn(features_raw.sizes(), generator, features_raw.options());
    return source.invert_renoised(features_raw, level, noise, observer);
}

StyleModel style_model(const model::LoadedModel& loaded) {
    const bool bound =
        loaded.denoiser->config().styles > 0 && loaded.denoiser->style().embedding.defined();
    return {loaded.manifest.style, loaded.denoiser, &loaded.layout, &loaded.standardization,
            loaded.manifest.kind == model::ModelKind::kBase && !bound};
}

at::Tensor model_mean_motion(const StyleModel& model, const at::Tensor& condition_raw, bool on_path,
                             int64_t window_overlap) {
    torch::NoGradGuard no_grad;
    const CosineSchedule schedule;
    auto one_step = make_ddim_grid(schedule.alpha_bars(), 1);
    TORCH_CHECK(one_step.ok(), one_step.status().message());
    // Guidance 0 is the null-condition prediction alone.
    StyleSampler sampler(model, condition_raw, *one_step, window_overlap,
                         /*guidance=*/on_path ? 1.0 : 0.0);
    const at::Tensor zeros =
        torch::zeros({condition_raw.size(0), condition_raw.size(1), model.layout->feature_dim()});
    return sampler.decode(zeros);
}

KeyframeMeasurement transfer_measurement(const StyleModel& source, const StyleModel& target,
                                         const at::Tensor& features_raw,
                                         const at::Tensor& condition_raw,
                                         const std::vector<std::vector<int>>& keyframes,
                                         const TransferOptions& options) {
    const Standardizer target_standardizer(*target.standardization);
    const Standardizer source_standardizer(*source.standardization);
    if (!(*source.standardization == *target.standardization) || options.keyframe_restyle == 0) {
        return keyframe_measurement(target_standardizer, *target.layout, features_raw, keyframes,
                                    &source_standardizer, options.keyframe_restyle);
    }
    // [B, 1, F]: the two models' mean posture difference on this path, per channel.
    const at::Tensor offset =
        (model_mean_motion(target, condition_raw, /*on_path=*/false, options.window_overlap) -
         model_mean_motion(source, condition_raw, /*on_path=*/false, options.window_overlap))
            .mean(/*dim=*/1, /*keepdim=*/true);
    return keyframe_measurement(target_standardizer, *target.layout,
                                features_raw + options.keyframe_restyle * offset, keyframes);
}

Status TransferOptions::validate() const {
    namespace limits = transfer_limits;
    // Each option against its range (util/transfer_limits.h), by its field's name.
    auto check = [](const auto& range, auto value) -> Status {
        using T = decltype(range.min);
        if (range.contains(static_cast<T>(value))) return {};
        std::string message = range.field;
        message += " ";
        message += range.format(static_cast<T>(value));
        message += " is outside ";
        message += range.text();
        return Status::invalid_argument(message);
    };
    SB_RETURN_IF_ERROR(check(limits::kSteps, steps));
    SB_RETURN_IF_ERROR(check(limits::kKeyframes, keyframes));
    SB_RETURN_IF_ERROR(check(limits::kMinGap, min_gap));
    SB_RETURN_IF_ERROR(check(limits::kAlpha, alpha));
    SB_RETURN_IF_ERROR(check(limits::kBlendFrames, blend_frames));
    SB_RETURN_IF_ERROR(check(limits::kKeyframeRestyle, keyframe_restyle));
    SB_RETURN_IF_ERROR(check(limits::kContent, content));
    SB_RETURN_IF_ERROR(check(limits::kRenoiseTime, renoise_time));
    SB_RETURN_IF_ERROR(check(limits::kInvertTime, invert_time));
    SB_RETURN_IF_ERROR(check(limits::kPathGuidance, path_guidance));
    if (seed > static_cast<uint64_t>(limits::kSeed.max)) {
        std::string message = "seed ";
        message += std::to_string(seed);
        message += " is outside ";
        message += limits::kSeed.text();
        return Status::invalid_argument(message);
    }
    if (window_overlap < 0) {
        return Status::invalid_argument("window overlap " + std::to_string(window_overlap) +
                                        " is negative");
    }
    return {};
}

Status check_bridgeable(const StyleModel& source, const StyleModel& target) {
    const std::string in_source = "source model '" + source.style + "'";
    const std::string in_target = "target model '" + target.style + "'";
    for (const StyleModel* side : {&source, &target}) {
        if (side->is_base) {
            return Status::invalid_argument(
                "'" + side->style +
                "' is a base model, not a style: transfer between the styles sites trained as "
                "its adapters (site_trainer train --base)");
        }
    }
    const std::string difference =
        motion::describe_difference(*source.layout, *target.layout, in_source, in_target);
    if (!difference.empty()) {
        return Status::invalid_argument(
            in_source + " and " + in_target + " cannot be bridged: " + difference +
            " (both styles must be trained on the same skeleton and features)");
    }
    const auto& a = source.denoiser->config();
    const auto& b = target.denoiser->config();
    if (a.feature_dim != b.feature_dim || a.condition_dim != b.condition_dim) {
        return Status::invalid_argument(
            in_source + " and " + in_target + " cannot be bridged: features x condition " +
            std::to_string(a.feature_dim) + " x " + std::to_string(a.condition_dim) + " vs " +
            std::to_string(b.feature_dim) + " x " + std::to_string(b.condition_dim));
    }
    return {};
}

std::vector<int> motion_keyframes(const motion::Motion& motion, double per_150_frames,
                                  int min_gap) {
    const std::vector<double> positions = joint_positions(motion);
    const std::vector<double> saliency =
        summed_joint_acceleration(positions, static_cast<size_t>(motion.frames()),
                                  static_cast<size_t>(motion.joints()), motion.fps);
    return select_keyframes(saliency, {.per_150_frames = per_150_frames, .min_gap = min_gap});
}

Result<motion::Motion> transfer_motion(const StyleModel& source, const StyleModel& target,
                                       const motion::Motion& input, const TransferOptions& options,
                                       const TransferProgress& progress,
                                       const WindowDenoiserFactory& window_denoisers) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_RETURN_IF_ERROR(check_bridgeable(source, target));
    SB_RETURN_IF_ERROR(input.validate().with_prefix("input motion"));
    const motion::FeatureLayout& layout = *source.layout;

    motion::Motion resampled = input;
    if (std::abs(input.fps - layout.fps) > 1e-9) {
        SB_ASSIGN_OR_RETURN(resampled, motion::resample(input, layout.fps));
    }
    const int frames = resampled.frames();
    if (frames < kMinTransferFrames) {
        return Status::invalid_argument("input motion has " + std::to_string(frames) +
                                        " frames at " + std::to_string(layout.fps) +
                                        " fps; transfer needs at least " +
                                        std::to_string(kMinTransferFrames) + " (" +
                                        std::to_string(kMinTransferFrames / layout.fps) + " s)");
    }
    SB_ASSIGN_OR_RETURN(motion::EncodedMotion encoded, motion::encode_motion(layout, resampled));

    const int64_t f = layout.feature_dim();
    const int64_t c = layout.condition_dim();
    torch::NoGradGuard no_grad;
    const at::Tensor features = torch::tensor(encoded.features).view({1, frames, f});
    const at::Tensor condition = torch::tensor(encoded.condition).view({1, frames, c});

    const CosineSchedule schedule;
    SB_ASSIGN_OR_RETURN(const DdimGrid full, make_ddim_grid(schedule.alpha_bars(), options.steps));
    const DdimGrid grid = transfer_grid(full, options);
    const int total = grid.steps();
    at::Tensor latent;
    {
        StyleSampler source_sampler(source, condition, grid, options.window_overlap,
                                    /*guidance=*/1.0, window_denoisers);
        // The levels below the renoise level are not stepped: report them as the start, so a
        // progress meter's rate counts only the steps that run.
        if (progress) progress("invert", renoise_level(grid, options), total);
        latent = source_latent(source_sampler, features, grid, options, /*stream=*/0,
                               [&](int level, const at::Tensor&) {
                                   if (progress) progress("invert", level, total);
                               });
    }
    StyleSampler target_sampler(target, condition, grid, options.window_overlap,
                                options.path_guidance, window_denoisers);
    const StepObserver decode_observer = [&](int level, const at::Tensor&) {
        if (progress) progress("decode", total - level, total);
    };
    at::Tensor out;
    if (options.method == TransferMethod::kVanilla) {
        out = target_sampler.decode(latent, nullptr, {}, decode_observer);
    } else {
        const std::vector<int> keyframes =
            motion_keyframes(resampled, options.keyframes, options.min_gap);
        const KeyframeMeasurement measurement =
            transfer_measurement(source, target, features, condition, {keyframes}, options);
        out = target_sampler.decode(latent, &measurement, kmcg_options(options.method, options),
                                    decode_observer);
    }
    if (!torch::isfinite(out).all().item<bool>()) {
        return Status::internal("transfer produced non-finite features (a broken model?)");
    }
    out = out.contiguous();
    motion::EncodedMotion transferred = encoded;
    transferred.features.assign(out.data_ptr<float>(), out.data_ptr<float>() + out.numel());
    return motion::decode_motion(layout, transferred, input.skeleton);
}

}  // namespace sb::diffusion
