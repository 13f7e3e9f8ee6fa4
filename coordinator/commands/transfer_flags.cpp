#include "coordinator/commands/transfer_flags.h"

#include <string>

#include "common/diffusion/transfer.h"
#include "common/util/cli.h"
#include "common/util/json.h"

namespace sb::coord {
namespace {

std::string default_text(double value) {
    return "(default " + json::dump(json::Value(value)) + ")";
}
std::string default_text(int64_t value) { return "(default " + std::to_string(value) + ")"; }

}  // namespace

void add_transfer_flags(cli::Command& command, diffusion::TransferOptions* options,
                        TransferFlagChoice choice) {
    const diffusion::TransferOptions defaults;
    command
        .add_int("--steps", "S", "DDIM steps " + default_text(int64_t{defaults.steps}),
                 &options->steps, 1, 1000)
        .add_double("--keyframes", "K",
                    "KMCG keyframes per 150 frames " + default_text(defaults.keyframes),
                    &options->keyframes, 0.01, 150.0);
    if (choice.min_gap) {
        command.add_int("--min-gap", "G",
                        "frames between keyframes " + default_text(int64_t{defaults.min_gap}),
                        &options->min_gap, 1);
    }
    command
        .add_double("--alpha", "A",
                    "KMCG gradient step on the normalised residual " + default_text(defaults.alpha),
                    &options->alpha, 0.0, 1e6)
        .add_int("--blend", "B",
                 "frames a keyframe's projection fades over, 0 = hard replacement " +
                     default_text(int64_t{defaults.blend_frames}),
                 &options->blend_frames, 0, 1000)
        .add_double("--keyframe-restyle", "W",
                    "how far keyframe poses move from the source's own towards their offset from "
                    "the source style's mean re-expressed in the target style's statistics: 0 = "
                    "the paper's KMCG, 1 = fully " +
                        default_text(defaults.keyframe_restyle),
                    &options->keyframe_restyle, 0.0, 1.0)
        .add_double("--content", "C",
                    "KMCG's content weight: each decoding step's clean estimate moves this share "
                    "of the way to the restyled source at every frame, 0 = the paper's KMCG " +
                        default_text(defaults.content),
                    &options->content, 0.0, 1.0)
        .add_int("--renoise", "T",
                 "noise each motion to diffusion time T before the deterministic inversion, 0 = "
                 "DDIB from the clean motion " +
                     default_text(defaults.renoise_time),
                 &options->renoise_time, int64_t{0}, int64_t{999})
        .add_int("--invert-to", "T",
                 "diffusion time the source is inverted to and the target decodes from, 999 = "
                 "pure noise (the paper's DDIB) " +
                     default_text(defaults.invert_time),
                 &options->invert_time, int64_t{1}, int64_t{999})
        .add_double("--path-guidance", "G",
                    "classifier-free guidance of the target model on the motion's path: x0 = null "
                    "+ G (path - null), 1 = the path-conditioned model alone " +
                        default_text(defaults.path_guidance),
                    &options->path_guidance, 0.0, 4.0);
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
    command.add_int("--seed", "S",
                    "seed of the KMCG projection and renoise noise " +
                        default_text(static_cast<int64_t>(defaults.seed)),
                    &options->seed);
}

}  // namespace sb::coord
