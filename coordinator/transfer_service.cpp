#include "coordinator/transfer_service.h"

#include <algorithm>

#include <spdlog/spdlog.h>

#include "common/diffusion/transfer.h"
#include "common/motion/bvh.h"

namespace sb::coord {

Result<std::shared_ptr<const model::LoadedModel>> ModelCache::get(const RegistryEntry& entry) {
    Key key{entry.style, entry.version};
    std::unique_lock guard(mutex_);
    while (true) {
        auto it = slots_.find(key);
        if (it == slots_.end()) break;
        if (it->second.model) {
            recent_.remove(key);
            recent_.push_front(key);
            return it->second.model;
        }
        loaded_.wait(guard);  // another thread is loading it
    }
    slots_[key].loading = true;
    guard.unlock();
    Result<model::LoadedModel> loaded =
        model::load_model_dir(registry_.version_dir(entry.style, entry.version));
    guard.lock();
    if (!loaded.ok()) {
        slots_.erase(key);
        loaded_.notify_all();
        return loaded.status().with_prefix("model " + entry.style + "/" + std::to_string(entry.version));
    }
    auto shared = std::make_shared<const model::LoadedModel>(std::move(*loaded));
    slots_[key] = Slot{shared, false};
    recent_.push_front(key);
    while (recent_.size() > capacity_) {
        // In-flight transfers keep their shared_ptr; eviction only drops the cache's reference.
        slots_.erase(recent_.back());
        recent_.pop_back();
    }
    loaded_.notify_all();
    spdlog::info("model cache: loaded {}/{} ({} cached)", entry.style, entry.version, recent_.size());
    return shared;
}

size_t ModelCache::size() const {
    std::lock_guard guard(mutex_);
    return recent_.size();
}

Result<std::string> TransferService::run(const net::TransferRequest& request, std::string_view bvh,
                                         const RegistryEntry& from, const RegistryEntry& to) {
    diffusion::TransferOptions options;
    SB_ASSIGN_OR_RETURN(options.method, diffusion::parse_transfer_method(request.method));
    options.steps = static_cast<int>(request.steps);
    options.keyframes = static_cast<double>(request.keyframes);
    options.alpha = request.alpha;
    options.seed = static_cast<uint64_t>(request.seed);
    if (request.blend_frames) options.blend_frames = static_cast<int>(*request.blend_frames);
    if (request.keyframe_restyle) options.keyframe_restyle = *request.keyframe_restyle;
    if (request.renoise_time) options.renoise_time = *request.renoise_time;
    SB_RETURN_IF_ERROR(options.validate());

    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::parse_bvh(bvh, "the motion sent"));
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> source, cache_.get(from));
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> target, cache_.get(to));
    diffusion::StyleModel source_model{from.style, source->denoiser, &source->layout,
                                       &source->standardization};
    diffusion::StyleModel target_model{to.style, target->denoiser, &target->layout,
                                       &target->standardization};
    SB_ASSIGN_OR_RETURN(motion::Motion output,
                        diffusion::transfer_motion(source_model, target_model, input, options));
    return motion::format_bvh(output);
}

}  // namespace sb::coord
