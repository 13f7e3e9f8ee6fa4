#pragma once

#include <cstdint>

#include "common/model/denoiser.h"
#include "common/util/status.h"

// Timings of the transfer path for `site_trainer bench` (its JSON keys encode_ms,
// decode_vanilla_ms, decode_kmcg_ms): DDIM inversion, vanilla decoding and KMCG decoding of one
// clip of the model's length, each as a whole transfer would run it (the per-transfer caches
// included).
namespace sb::diffusion {

struct TransferBench {
    int64_t frames = 0;            // frames of the clip (the model's clip length)
    int steps = 0;                 // DDIM steps
    double encode_ms = 0;          // inversion x0 -> latent
    double decode_vanilla_ms = 0;  // latent -> x0, plain DDIM
    double decode_kmcg_ms = 0;     // latent -> x0 with KMCG (gradient + projection, K = 5/150)
};

// Median over `repeats` runs (after one warm-up run) with a model of any weights (timings do not
// depend on them). Uses the calling thread's LibTorch thread setting.
Result<TransferBench> bench_transfer(model::Denoiser denoiser, int steps = 50, int repeats = 3);

}  // namespace sb::diffusion
