#pragma once

#include <cstdint>
#include <memory>

#include "common/diffusion/bridge.h"
#include "common/util/status.h"

// Continuous batching of concurrent transfers at diffusion-step boundaries.
//
// Each transfer still runs on its own thread through the unchanged transfer_motion (renoising,
// DDIM inversion, vanilla or KMCG decoding, windows: the same code as an unbatched transfer).
// Only its model calls move: the window denoisers of a StepBatcher (window_denoisers(), passed to
// transfer_motion) hand every call to the batcher's one thread, which stacks the windows of every
// call waiting at that moment that uses the same model in the same mode and runs one decoder
// forward over them. A transfer joins the batch at its next model call and leaves when its
// sampler is destroyed (when its inversion or decoding is done).
//
// What may share a call: rows of one model (the source model inverting and the target model
// decoding are different groups; a model that is one transfer's source and another's target
// serves both in one group) in one mode (without gradient: inversion and vanilla decoding; with
// gradient: KMCG), of one window length. Rows may be at different diffusion steps and carry
// different conditions: each row brings its own condition memory and its own step's FiLM vectors
// and time tokens (model::DenoiserCache, computed once per transfer on its own thread), which the
// decoder takes per row. The windows of one long motion are rows like any other; they always go
// into the same call (the blend needs all of them), so a transfer with more windows than
// max_batch runs alone.
//
// KMCG needs each transfer's own gradient: the forward with gradient keeps the stacked graph; the
// transfer's backward (from its own autograd, through the blend and the residual) sends the
// cotangent of its rows; once every member of that call has sent its, one backward over the
// stack returns each its rows of the input gradient. No operation of the decoder mixes rows
// (layer norms per token, attention within a row), so each row's result is its unbatched result
// up to the rounding of GEMMs over more rows (tests: within 1e-5 of the largest magnitude).
namespace sb::diffusion {

struct BatchOptions {
    // Windows (rows) stacked into one model call, at most; 1 steps each transfer alone (still
    // on the batcher's thread). A transfer with more windows than this runs alone.
    int max_batch = 8;
    // The longest a model call waits for other transfers to reach theirs (ms). The batch runs
    // as soon as every transfer bound to the batcher is waiting, or max_batch rows are; this
    // bounds the wait for a transfer busy elsewhere (parsing, keyframes, finishing).
    double queue_delay_ms = 2.0;
    int torch_threads = 1;  // LibTorch intra-op threads of the batcher's thread

    Status validate() const;  // max_batch in [1, 4096], queue_delay_ms in [0, 1000], threads >= 1
};

// Counts of what the batcher ran, for tests, logs and benchmarks.
struct BatchStats {
    int64_t forward_calls = 0;    // decoder forwards run
    int64_t backward_calls = 0;   // KMCG backwards run (one per forward with gradient)
    int64_t rows = 0;             // windows over all forwards
    int64_t requests = 0;         // transfer steps served by the forwards
    int64_t shared_calls = 0;     // forwards that served more than one transfer
    int64_t max_rows = 0;         // most windows in one forward
    int64_t max_requests = 0;     // most transfer steps in one forward
    int64_t max_shared_rows = 0;  // most windows in a forward that served several transfers
    double model_cpu_s = 0;       // CPU time of the batcher's thread in model calls (all of them)
    double stack_cpu_s = 0;       // of which stacking the rows' states and inputs
};

// The batcher: one thread that runs the model calls of every transfer bound to it. Thread-safe.
// Destroy it only after every transfer using it has returned.
class StepBatcher {
public:
    // options must validate (a broken invariant otherwise: throws).
    explicit StepBatcher(const BatchOptions& options);
    ~StepBatcher();
    StepBatcher(const StepBatcher&) = delete;
    StepBatcher& operator=(const StepBatcher&) = delete;

    // For transfer_motion / StyleSampler: window denoisers bound to this batcher. Each prepares
    // its model's cache on the calling thread (as CachedModelDenoiser) and counts as a client of
    // the batcher until destroyed. The factory refers to this batcher (keep it alive).
    WindowDenoiserFactory window_denoisers();

    // While held, no new forward starts (calls queue; backwards of running KMCG steps still
    // run): to drain, and for tests that need calls to queue up before they run.
    void hold();
    void release();

    BatchStats stats() const;
    int clients() const;  // window denoisers bound to the batcher now
    int queued() const;   // forward calls waiting to run

    struct State;  // the thread's shared state (batched_steps.cpp)

private:
    std::unique_ptr<State> state_;
};

}  // namespace sb::diffusion
