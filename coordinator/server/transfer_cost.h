#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/motion/motion_size.h"
#include "common/net/protocol.h"
#include "common/util/status.h"
#include "coordinator/store/registry.h"

// Admission by cost: what a transfer will cost, estimated on the server's loop before it is
// queued, from the request (steps, path guidance), the motion's header (its frames at the source
// model's rate) and the models' manifests and registry entries (clip length, weights size), and
// the bound on what one client may have running or waiting at once (ServerLimits::
// max_cost_per_client), so one client's maximum-cost transfers cannot take every thread and
// worker from the others.
//
// The estimate counts the denoiser's work as steps x windows x rows x parameters: every DDIM
// step of the grid runs each window once inverting (source model) and once decoding (target
// model), a window is `rows` frames (twice that with classifier-free path guidance, which runs
// the null condition beside the path), and a model call costs about its parameters per row. It
// is a count, not a time: 1 unit is 1e9 parameter-rows (about 2 GFLOP).
namespace sb::coord {

struct TransferCost {
    int64_t steps = 0;      // DDIM steps of the request's grid
    int64_t frames = 0;     // the motion's frames at the source model's rate
    int64_t windows = 0;    // windows of the source model's clip over them, a third overlapping
    int64_t rows = 0;       // frames a model call runs per window (x2 with path guidance)
    double parameters = 0;  // the two models' parameters together (weights bytes / 4)
    double units = 0;       // steps x windows x rows x parameters / 1e9

    // "1000 steps x 225 windows x 120 rows x 0.4 M parameters = 10800".
    std::string describe() const;
};

// Windows of `clip_frames` over `frames` overlapping by at least `min_overlap` (as
// diffusion::plan_windows lays them out): 1 when the motion fits in one clip.
int64_t window_count(int64_t frames, int64_t clip_frames, int64_t min_overlap);

// Parameters of the models a transfer from `from` to `to` runs: each one's weights bytes / 4
// (float32), an adapter's with its base's (from `bases`), the two added.
double transfer_parameters(const RegistryEntry& from, const RegistryEntry& to,
                           const std::vector<RegistryEntry>& bases);

// The estimate for `request` of the motion `header` describes, for a source model of
// `model_fps` (0: unknown, the motion's own rate is taken) and `clip_frames` (0: unknown, 150).
TransferCost estimate_transfer_cost(const net::TransferRequest& request,
                                    const motion::BvhHeader& header, double model_fps,
                                    int64_t clip_frames, double parameters);

// Ok when `client`, holding transfers of `held` units running or waiting, may add `cost`:
// InvalidArgument when the transfer alone is over `max_cost_per_client` (it never fits: fewer
// steps or a shorter motion), Unavailable (busy) when it fits only once some of the client's
// own transfers finish. Both name max_cost_per_client and the numbers.
Status check_client_cost(const std::string& client, double held, const TransferCost& cost,
                         double max_cost_per_client);

}  // namespace sb::coord
