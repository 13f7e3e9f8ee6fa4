#include "coordinator/commands/transfer_flags.h"

#include <string>

#include "common/diffusion/transfer.h"
#include "common/util/cli.h"
#include "common/util/json.h"
#include "common/util/transfer_limits.h"

namespace sb::coord {
namespace {

std::string default_text(double value) {
    return "(default " + json::dump(json::Value(value)) + ")";
}
std::string default_text(int64_t value) { return "(default " + std::to_string(value) + ")"; }

// An int field's bound from its int64 range (every range fits in an int).
int as_int(int64_t bound) { return static_cast<int>(bound); }

}  // namespace

void add_transfer_flags(cli::Command& command, diffusion::TransferOptions* options,
                        TransferFlagChoice choice) {
    namespace limits = transfer_limits;
    const diffusion::TransferOptions defaults;
    command
        .add_int(limits::kSteps.flag, "S", "DDIM steps " + default_text(int64_t{defaults.steps}),
                 &options->steps, as_int(limits::kSteps.min), as_int(limits::kSteps.max))
        .add_double(limits::kKeyframes.flag, "K",
                    "KMCG keyframes per 150 frames " + default_text(defaults.keyframes),
                    &options->keyframes, limits::kKeyframes.min, limits::kKeyframes.max);
    if (choice.min_gap) {
        command.add_int(limits::kMinGap.flag, "G",
                        "frames between keyframes " + default_text(int64_t{defaults.min_gap}),
                        &options->min_gap, as_int(limits::kMinGap.min),
                        as_int(limits::kMinGap.max));
    }
    command
        .add_double(limits::kAlpha.flag, "A",
                    "KMCG gradient step on the normalised residual " + default_text(defaults.alpha),
                    &options->alpha, limits::kAlpha.min, limits::kAlpha.max)
        .add_int(limits::kBlendFrames.flag, "B",
                 "frames a keyframe's projection fades over, 0 = hard replacement " +
                     default_text(int64_t{defaults.blend_frames}),
                 &options->blend_frames, as_int(limits::kBlendFrames.min),
                 as_int(limits::kBlendFrames.max))
        .add_double(limits::kKeyframeRestyle.flag, "W",
                    "how far keyframe poses move from the source's own towards their offset from "
                    "the source style's mean re-expressed in the target style's statistics: 0 = "
                    "the paper's KMCG, 1 = fully " +
                        default_text(defaults.keyframe_restyle),
                    &options->keyframe_restyle, limits::kKeyframeRestyle.min,
                    limits::kKeyframeRestyle.max)
        .add_double(limits::kContent.flag, "C",
                    "KMCG's content weight: each decoding step's clean estimate moves this share "
                    "of the way to the restyled source at every frame, 0 = the paper's KMCG " +
                        default_text(defaults.content),
                    &options->content, limits::kContent.min, limits::kContent.max)
        .add_int(limits::kRenoiseTime.flag, "T",
                 "noise each motion to diffusion time T before the deterministic inversion, 0 = "
                 "DDIB from the clean motion " +
                     default_text(defaults.renoise_time),
                 &options->renoise_time, limits::kRenoiseTime.min, limits::kRenoiseTime.max)
        .add_int(limits::kInvertTime.flag, "T",
                 "diffusion time the source is inverted to and the target decodes from, 999 = "
                 "pure noise (the paper's DDIB) " +
                     default_text(defaults.invert_time),
                 &options->invert_time, limits::kInvertTime.min, limits::kInvertTime.max)
        .add_double(limits::kPathGuidance.flag, "G",
                    "classifier-free guidance of the target model on the motion's path: x0 = null "
                    "+ G (path - null), 1 = the path-conditioned model alone " +
                        default_text(defaults.path_guidance),
                    &options->path_guidance, limits::kPathGuidance.min, limits::kPathGuidance.max);
    if (choice.noise) {
        command.add_value(
            "--noise", "N",
            "what projected keyframes are noised with: fresh (MCG) or predicted (the model's own "
            "noise estimate) (default " +
                std::string(diffusion::measurement_noise_name(defaults.measurement_noise)) + ")",
            [options](std::string_view text) -> Status {
                SB_ASSIGN_OR_RETURN(options->measurement_noise,
                                    diffusion::parse_measurement_noise(text));
                return {};
            });
    }
    command.add_int(limits::kSeed.flag, "S",
                    "seed of the KMCG projection and renoise noise " +
                        default_text(static_cast<int64_t>(defaults.seed)),
                    &options->seed, static_cast<uint64_t>(limits::kSeed.min),
                    static_cast<uint64_t>(limits::kSeed.max));
}

}  // namespace sb::coord
