#pragma once

#include <cstdint>
#include <iostream>
#include <optional>
#include <string>

#include "common/util/cli.h"
#include "common/util/status.h"
#include "site_trainer/dp_statistics.h"
#include "site_trainer/trainer.h"

// `site_trainer train` as a library call: run_train reads a site's BVH files, trains (progress on
// stderr, checkpoints in the model directory) and writes the model directory; print() renders
// the summary as text or one line of JSON.
namespace sb::site {

// The trainer options `site_trainer train` starts from: the library's, with the position loss
// at weight 1 (TrainerOptions::position_weight; measured on real walks, the transfers' FMD to the
// target fell by a sixth: docs/transfer-quality.md). DP-SGD runs train without it.
TrainerOptions train_defaults();

struct TrainOptions {
    std::string data_dir;            // directory of the site's .bvh files
    std::string style;               // style name (the name rule)
    std::string out_dir;             // model directory to write (checkpoint, manifest, weights)
    std::string preset = "small";    // tiny | small | paper
    int64_t steps = 2000;            // optimizer steps in total (a resumed run counts on)
    int64_t checkpoint_every = 500;  // steps between checkpoints; 0: only at the end / Ctrl-C
    int64_t stride = 8;              // frames between clip starts
    bool mirror = false;             // also train on each file's left-right mirror image
    int threads = 1;                 // LibTorch intra-op threads
    bool resume = false;             // continue from out_dir's checkpoint
    TrainerOptions trainer = train_defaults();  // batch, seed, learning rate, losses
    // DP-SGD (any of these turns it on); the noise comes from dp_noise or from dp_epsilon.
    double dp_epsilon = 0;         // target / budget; 0 = none
    double dp_noise = 0;           // sigma; 0 = derive from dp_epsilon
    double dp_delta = 1e-5;        // below 1 / units
    double dp_clip = 1.0;          // per-unit gradient L2 bound
    std::string dp_unit = "file";  // privacy unit: file | clip
    int64_t dp_noise_draws = 1;    // diffusion times per unit, averaged before clipping
    DpStatisticsOptions dp_stats;  // the standardization statistics' release under DP
    bool dp_requested = false;     // a DP option was given: train with DP-SGD
    // An adapter of a base (pretrain) instead of a model from scratch: only the adapter trains,
    // the data are standardized with the base's statistics (none of the data's are published).
    std::string base_dir;          // the base's model directory; empty: a model of its own
    std::string adapter = "film";  // embedding | film | lowrank (model/config.h AdapterKind)
    int64_t dp_unit_clips = 1;     // adapter DP: clips per joining unit per step
    double dp_choice_noise = 4.0;  // adapter DP: noise of the starting style's vote counts
    bool lr_given = false;         // --lr given (else the adapter's own default)
    // A model of its own standardized with another model's statistics and layout (a base's:
    // public data), so that no statistic of this site's data is published. Empty: the data's.
    std::string statistics_from;

    // The usage checks of train (exit 2 there): style name, preset, DP options, trainer options.
    Status validate() const;
};

// What DP-SGD spent, for a run with it.
struct TrainPrivacy {
    std::string unit;    // "file" or "clip"
    double epsilon = 0;  // spent after `steps`, at `delta`
    double delta = 0;
    double noise_multiplier = 0;
    double sample_rate = 0;  // q
    double clip_norm = 0;
};

struct TrainReport {
    std::string model;  // the model directory written
    std::string style;
    std::string base;        // an adapter's base (name), empty for a model of its own
    std::string init_style;  // an adapter's starting public style
    int64_t parameters = 0;  // trained parameters (the adapter's, for an adapter)
    std::string preset;
    int64_t steps = 0;  // optimizer steps done in total
    int64_t clips = 0;  // training clips
    double first_loss = 0;
    double final_loss = 0;
    double seconds = 0;                   // wall time of this run's training loop
    std::optional<TrainPrivacy> privacy;  // DP-SGD runs only
};

// Validates `options`, trains and writes options.out_dir. Installs the SIGINT/SIGTERM handlers
// once the data are read: a stop writes the checkpoint and returns Cancelled naming it (run
// again with resume). Errors: the usage errors of validate(); an out_dir that already holds a
// model or checkpoint without resume, or no checkpoint with resume; unreadable data; a DP budget
// the run cannot keep; a non-finite loss; Cancelled when the DP budget ended the run early (the
// model of the last step is written then).
Result<TrainReport> run_train(const TrainOptions& options);
// The adapter half of run_train (options.base_dir set): adapter_command.cpp.
Result<TrainReport> run_train_adapter(const TrainOptions& options);
// The adapter's learning rate when --lr is not given.
inline constexpr double kAdapterDefaultLr = 2e-3;
// ... and with DP-SGD.
inline constexpr double kAdapterDpDefaultLr = 5e-3;
// The flags of `site_trainer train`, written into `config` (and `json`) as they are parsed; each
// option's starting value is its default (cli::Command::declared).
cli::Command train_command_line(TrainOptions& config, bool& json);
// After a parse: the defaults that depend on other options. With --base: an adapter's steps
// (600; with DP 100) and learning rate (kAdapterDefaultLr; with DP kAdapterDpDefaultLr), and
// under DP its clip (0.1), batch (64) and noise draws (2). Without: DP-SGD's position weight 0.
// A flag given on the command line is kept.
void resolve_train_defaults(const cli::Command& command, TrainOptions& config);
// JSON: one object on one line (model, style, preset, steps, clips, first_loss, final_loss,
// seconds, and dp_epsilon, dp_delta, dp_noise_multiplier, dp_sample_rate for DP-SGD runs).
void print(const TrainReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::site
