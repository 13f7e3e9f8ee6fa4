#pragma once

#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include "common/diffusion/transfer.h"
#include "common/util/status.h"

// `coordinator transfer` as a library call: run_transfer does the transfer (here with a store's
// models, or through a running coordinator) and writes the output; print() says what it did.
// transfer_command (commands.h) parses the words into TransferCommandOptions and calls both.
namespace sb::coord {

struct TransferCommandOptions {
    std::string store;              // model store root (holds models/); local transfers
    std::string connect;            // tcp://HOST:PORT of a coordinator; remote transfers
    std::string key;                // this client's secret key file (remote)
    std::string coordinator_key;    // the coordinator's public key file, pinned (remote)
    std::string receipt_path;       // where to save the coordinator's signed receipt (remote)
    int timeout_s = 600;            // how long a remote transfer may take, seconds
    bool coordinator_only = false;  // remote: the coordinator's own threads, never a worker
    bool threads_given = false;     // --threads was on the command line
    bool blend_given = false;       // --blend was on the command line (sent only then)
    bool restyle_given = false;     // --keyframe-restyle was on the command line
    bool content_given = false;     // --content was on the command line
    bool renoise_given = false;     // --renoise was on the command line
    bool invert_given = false;      // --invert-to was on the command line
    bool guidance_given = false;    // --path-guidance was on the command line
    std::string from_style;         // style of the input motion
    std::string to_style;           // style to transfer to
    std::string motion_path;        // input BVH
    std::string out_path;           // output BVH (replaced atomically)
    std::string method{diffusion::transfer_method_name(diffusion::TransferOptions{}.method)};
    int64_t version = 0;                 // both models' version; 0 = latest
    int64_t from_version = 0;            // overrides version for the source model
    int64_t to_version = 0;              // overrides version for the target model
    int threads = 1;                     // LibTorch intra-op threads (local)
    diffusion::TransferOptions options;  // steps, keyframes, alpha, ... (method from `method`)

    bool remote() const { return !connect.empty(); }

    // The usage checks of `coordinator transfer` (exit 2 there).
    Status validate() const;
};

struct TransferReport {
    std::string from_style;
    int64_t from_version = 0;  // the version used (resolved from 0 = latest)
    std::string to_style;
    int64_t to_version = 0;
    std::string method;                  // "vanilla", "projection", "kmcg"
    diffusion::TransferOptions options;  // as used
    int64_t frames_in = 0;
    double fps_in = 0;
    int64_t frames_out = 0;
    double fps_out = 0;
    double seconds = 0;  // wall time of the transfer itself
    std::string output;  // the file written
    // The frames of the output that projection and KMCG pinned to the source's poses (the
    // keyframes transfer_motion picks); empty for vanilla, which pins none.
    std::vector<int> keyframe_frames;
    bool remote = false;
    std::string coordinator;  // remote: the endpoint
    int64_t audit_seq = 0;    // remote: the coordinator's audit record of the request
    std::string worker;       // remote: the transfer worker that ran it (its receipt says)
};

// Validates `options`, transfers, writes options.out_path. Errors: the usage errors of validate(),
// then missing models or motion, unbridgeable models, a coordinator's refusal (naming the cause).
// Sets LibTorch's thread count (options.threads) for a local transfer.
Result<TransferReport> run_transfer(const TransferCommandOptions& options);

// JSON: one object on one line, the keys of transfer_command.cpp's header comment.
void print(const TransferReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::coord
