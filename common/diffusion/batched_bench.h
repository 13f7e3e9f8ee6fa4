#pragma once

#include <cstdint>
#include <vector>

#include "common/diffusion/batched_steps.h"
#include "common/diffusion/transfer.h"
#include "common/motion/motion.h"
#include "common/util/status.h"

// Throughput of concurrent transfers with and without step batching (batched_steps.h), for
// `site_trainer bench --transfer-batch C` (docs/benchmarks.md).
namespace sb::diffusion {

struct ConcurrentTransferTimes {
    double wall_s = 0;               // from the first start to the last end
    double cpu_s = 0;                // CPU time of the process over the same span (all threads)
    double transfers_per_s = 0;      // transfers / wall_s
    double transfers_per_cpu_s = 0;  // transfers / cpu_s: the one-core rate, whatever else runs
    double p50_ms = 0;               // latency of one transfer (its own start to end)
    double p95_ms = 0;
};

struct ConcurrentTransferBench {
    int concurrency = 0;                // transfers running at once (one thread each)
    int transfers = 0;                  // in each mode: concurrency x rounds
    ConcurrentTransferTimes unbatched;  // each thread runs its transfers alone
    ConcurrentTransferTimes batched;    // the same transfers through one StepBatcher
    BatchStats stats;                   // of the batched run
};

// Runs `rounds` transfers of inputs[i % inputs.size()] on each of `concurrency` threads at once,
// first each alone (as `coordinator serve` with as many workers), then through one StepBatcher
// with `batching`. Every thread uses `torch_threads` LibTorch threads (as the batcher's). The
// batched outputs are checked against the unbatched ones (1e-4 of the largest magnitude): a
// benchmark of wrong answers is an error. One run of each mode, after one warm-up transfer.
Result<ConcurrentTransferBench> bench_concurrent_transfers(
    const StyleModel& source, const StyleModel& target, const std::vector<motion::Motion>& inputs,
    const TransferOptions& options, int concurrency, int rounds, const BatchOptions& batching);

}  // namespace sb::diffusion
