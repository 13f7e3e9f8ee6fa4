#pragma once

#include <cstdint>
#include <iostream>
#include <optional>
#include <string>

#include "common/diffusion/batched_bench.h"
#include "common/util/status.h"

// `site_trainer bench` as a library call, on random data of a 22-joint skeleton's shape (F = 137,
// C = 3): run_bench times training steps and a transfer's DDIM passes, run_transfer_batch_bench
// times concurrent transfers unbatched and step-batched; print() renders either as text or one
// line of JSON (the keys: bench_command.cpp).
namespace sb::site {

struct BenchOptions {
    std::string preset = "small";  // tiny | small | paper
    int threads = 1;               // LibTorch intra-op threads
    int64_t batch = 32;            // clips per training step
    int repeats = 0;               // timed training steps; 0: 20 for tiny, 5 otherwise
    bool dp = false;               // also time a DP-SGD step of the same preset and batch
    // Instead of the above (run_transfer_batch_bench): this many concurrent transfers (0: off).
    int transfer_batch = 0;
    int transfer_rounds = 2;               // transfers per concurrent thread
    int transfer_frames = 0;               // frames of each motion (0: the preset's clip length)
    std::string transfer_method = "kmcg";  // vanilla | projection | kmcg
    double transfer_delay_ms = diffusion::BatchOptions{}.queue_delay_ms;  // batch queue delay

    // The usage checks of bench: a known preset and transfer method.
    Status validate() const;
};

// Medians over `repeats` steps after two warm-up steps; milliseconds.
struct BenchReport {
    std::string preset;
    int64_t params = 0;  // the preset's parameters
    int threads = 1;
    int64_t batch = 0;
    int64_t frames = 0;       // per clip
    int64_t feature_dim = 0;  // F
    int ddim_steps = 0;       // of the transfer timings
    int repeats = 0;
    double train_step_ms = 0;      // wall time
    double train_step_min_ms = 0;  // fastest step
    double train_step_cpu_ms = 0;  // CPU time of the process (all threads)
    double clips_per_s = 0;
    double train_rss_growth_mb = 0;  // resident memory grown over the timed steps
    struct DpStep {
        double step_ms = 0;
        double step_cpu_ms = 0;
        double over_plain_cpu = 0;  // DP step CPU / plain step CPU
    };
    std::optional<DpStep> dp;  // with BenchOptions::dp
    double encode_ms = 0;      // DDIM inversion of one clip
    double decode_vanilla_ms = 0;
    double decode_kmcg_ms = 0;
    double peak_rss_mb = 0;
};

struct TransferBatchBenchReport {
    std::string preset;
    int threads = 1;
    int frames = 0;  // per motion
    int ddim_steps = 0;
    std::string method;
    int rounds = 0;  // transfers per concurrent thread
    int max_batch = 0;
    double queue_delay_ms = 0;
    diffusion::ConcurrentTransferBench bench;

    double speedup() const;        // batched / unbatched transfers per second
    double cpu_speedup() const;    // the same per CPU second
    double rows_per_call() const;  // windows per batched model call
};

// Errors: the usage errors of validate(); a failed transfer check (batched outputs that differ
// from unbatched ones). Both set LibTorch's thread count (options.threads).
Result<BenchReport> run_bench(const BenchOptions& options);
Result<TransferBatchBenchReport> run_transfer_batch_bench(const BenchOptions& options);
void print(const BenchReport& report, bool json, std::ostream& out = std::cout);
void print(const TransferBatchBenchReport& report, bool json, std::ostream& out = std::cout);

}  // namespace sb::site
