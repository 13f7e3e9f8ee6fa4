#pragma once

// The command-line flags of a style transfer's options (diffusion::TransferOptions), defined once
// for every program that takes them: `coordinator transfer`, `coordinator transfer --batch` and
// `evaluate`. Torch-free: TransferOptions is only declared here.
namespace sb::cli {
class Command;
}
namespace sb::diffusion {
struct TransferOptions;
}

namespace sb::coord {

// The optional flags a program offers beside the common ones.
struct TransferFlagChoice {
    bool min_gap = false;  // --min-gap G (frames between keyframes)
    bool noise = false;    // --noise fresh|predicted (what projected keyframes are noised with)
};

// Registers --steps, --keyframes, --alpha, --blend, --keyframe-restyle, --content, --renoise,
// --path-guidance and --seed (and the chosen optional flags) on `command`. Each one writes its
// field of *options as it is parsed, so fields whose flag is not given keep their value, and each
// help line ends with "(default X)", X the field's value in TransferOptions{}. `options` must
// outlive the parse.
void add_transfer_flags(cli::Command& command, diffusion::TransferOptions* options,
                        TransferFlagChoice choice = {});

}  // namespace sb::coord
