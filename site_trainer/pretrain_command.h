#pragma once

#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include "common/util/cli.h"
#include "common/util/status.h"
#include "site_trainer/trainer.h"

// `site_trainer pretrain` as a library call: one style-conditioned denoiser (a base) trained on
// public motion capture of several styles (ROOT/<style>/*.bvh), with its own standardization
// from those data. Sites then train small adapters of it (`train --base`).
namespace sb::site {

struct PretrainOptions {
    std::string data_root;            // ROOT: one directory of .bvh files per public style
    std::string out_dir;              // the base's model directory
    std::string name = "base";        // the base's name (its manifest's style field)
    std::vector<std::string> styles;  // the style directories to use; empty: every one of ROOT
    std::string preset = "tiny";      // tiny | small | paper
    int64_t steps = 20000;            // optimizer steps in total
    int64_t checkpoint_every = 1000;  // steps between checkpoints; 0: only at the end / Ctrl-C
    int64_t stride = 8;               // frames between clip starts
    bool mirror = true;               // also train on each file's left-right mirror image
    int threads = 1;                  // LibTorch intra-op threads
    bool resume = false;              // continue from out_dir's checkpoint
    bool lr_decay = false;            // cosine learning-rate decay over `steps` (to a tenth)
    // Dropout of the denoiser's attention and feed-forward outputs while it trains (negative:
    // the preset's). A base sees far more clips than it has parameters, so it underfits rather
    // than overfits, and dropout only costs it fit.
    double dropout = -1.0;
    // The standardization's spread: "pooled" (every clip's frames together, as train) or
    // "within-style" (each channel's standard deviation about each style's own mean, averaged
    // over the styles with equal weight), which leaves out how far the styles' means lie apart,
    // so a style's own motion fills the standardized range the noise schedule is made for.
    std::string scale = "pooled";
    TrainerOptions trainer;  // batch, seed, lr, losses, style dropout (no DP)

    Status validate() const;
};

struct PretrainReport {
    std::string model;
    std::string name;
    std::vector<std::string> styles;   // table order (rows 1..S)
    std::vector<int64_t> style_clips;  // clips per style
    int64_t steps = 0;
    int64_t clips = 0;
    int64_t parameters = 0;
    double first_loss = 0;
    double final_loss = 0;
    double seconds = 0;
};

// The default trainer options of pretrain: train's, with the position loss at weight 1.
TrainerOptions pretrain_defaults();

// Reads every style directory (all on one skeleton), trains and writes out_dir as a base
// (manifest kind "base"). Stops and resumes as run_train does.
Result<PretrainReport> run_pretrain(const PretrainOptions& options);
void print(const PretrainReport& report, bool json, std::ostream& out = std::cout);

// The command line of `site_trainer pretrain` before it becomes PretrainOptions: the options
// start at pretrain's defaults, and finish() turns --styles and --no-mirror into them.
struct PretrainArgs {
    PretrainOptions options;
    std::string styles;  // --styles A,B,...
    bool no_mirror = false;
    bool json = false;

    PretrainArgs();
    void finish();
};
// The flags of `site_trainer pretrain`, written into `words` as they are parsed; each option's
// starting value is its default (cli::Command::declared).
cli::Command pretrain_command_line(PretrainArgs& words);

int pretrain_command(const std::vector<std::string>& args);

}  // namespace sb::site
