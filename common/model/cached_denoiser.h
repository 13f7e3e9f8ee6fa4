#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <map>
#include <vector>

#include "common/diffusion/ddim.h"
#include "common/model/denoiser.h"

// A Denoiser bound to one condition and one step grid, as the DDIM / KMCG samplers want it
// (diffusion::X0Denoiser): the condition encoder, its cross-attention keys/values and the time
// state of every grid timestep are computed once, in the constructor.
namespace sb::model {

class CachedDenoiser : public diffusion::X0Denoiser {
public:
    // cond: [B, T, C] standardized (B = 1 broadcasts over any sample batch); timesteps: every t
    // predict_x0 will be asked for (e.g. DdimGrid::timesteps). The model should be in eval mode
    // and frozen; the cache is built without gradients.
    CachedDenoiser(Denoiser model, const at::Tensor& cond, const std::vector<int64_t>& timesteps);

    // x_t: [B, T, F]; t must be one of the constructor's timesteps (std::invalid_argument
    // otherwise). Differentiable in x_t.
    at::Tensor predict_x0(const at::Tensor& x_t, int64_t t) override;

private:
    Denoiser model_;
    DenoiserCache cache_;
    std::map<int64_t, size_t> step_index_;
};

}  // namespace sb::model
