#pragma once

#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include "common/util/status.h"

// `site_trainer sample` as a library call: run_sample writes DDIM samples of a model as BVH files,
// print() lists them (one path per line, or one line of JSON).
namespace sb::site {

struct SampleOptions {
    std::string model_dir;  // model directory written by train
    std::string out_dir;    // directory for the BVH files (created if missing)
    std::string data_dir;   // conditions from random clips of these BVH files; empty: a straight
                            // walk at the style's mean speed
    int count = 4;          // motions to write
    uint64_t seed = 0;      // noise and clip choice
    int steps = 50;         // DDIM steps (eta = 0)
    int threads = 1;        // LibTorch intra-op threads
};

struct SampleReport {
    std::string style;               // the model's
    std::string condition;           // "straight_walk" or "data"
    int steps = 0;                   // DDIM steps
    std::vector<std::string> files;  // written: OUT/<style>_sample_<i>.bvh, i = 0..count-1
};

// Errors: a model directory that does not load; --data files that do not load or do not match
// the model's skeleton and layout (named with --data); an unwritable output directory.
Result<SampleReport> run_sample(const SampleOptions& options);
// JSON: {"style", "condition", "steps", "files"} on one line.
void print(const SampleReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::site
