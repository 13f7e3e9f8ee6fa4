#include "common/model/cached_denoiser.h"

#include <torch/torch.h>

#include <stdexcept>

namespace sb::model {

CachedDenoiser::CachedDenoiser(Denoiser model, const at::Tensor& cond,
                               const std::vector<int64_t>& timesteps)
    : model_(std::move(model)) {
    torch::NoGradGuard no_grad;
    cache_ = model_->prepare(cond, timesteps);
    for (size_t i = 0; i < timesteps.size(); ++i) step_index_.emplace(timesteps[i], i);
}

at::Tensor CachedDenoiser::predict_x0(const at::Tensor& x_t, int64_t t) {
    auto it = step_index_.find(t);
    if (it == step_index_.end()) {
        throw std::invalid_argument("CachedDenoiser: timestep " + std::to_string(t) +
                                    " is not on the grid the cache was built for");
    }
    return model_->forward_cached(x_t, it->second, cache_);
}

}  // namespace sb::model
