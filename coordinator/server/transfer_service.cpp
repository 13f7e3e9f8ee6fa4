#include "coordinator/server/transfer_service.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

#include "common/diffusion/transfer.h"
#include "common/motion/bvh.h"
#include "common/motion/motion_size.h"
#include "coordinator/store/model_store.h"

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
    Result<model::LoadedModel> loaded = model::load_model_dir(
        registry_.version_dir(entry.style, entry.version),
        [models = models_dir_of(registry_.version_dir(entry.style, entry.version))](
            const model::AdapterRecord& r) {
            return find_base_dir(models, r.base, r.base_sha256);
        });
    guard.lock();
    if (!loaded.ok()) {
        slots_.erase(key);
        loaded_.notify_all();
        return loaded.status().with_prefix("model " + entry.style + "/" +
                                           std::to_string(entry.version));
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
    spdlog::info("model cache: loaded {}/{} ({} cached)", entry.style, entry.version,
                 recent_.size());
    return shared;
}

Result<motion::FeatureLayout> ModelCache::layout(const RegistryEntry& entry) const {
    {
        std::lock_guard guard(mutex_);
        auto it = slots_.find(Key{entry.style, entry.version});
        if (it != slots_.end() && it->second.model) return it->second.model->layout;
    }
    Result<motion::FeatureLayout> layout =
        model_layout(registry_.version_dir(entry.style, entry.version));
    if (!layout.ok()) {
        return layout.status().with_prefix("model " + entry.style + "/" +
                                           std::to_string(entry.version));
    }
    return layout;
}

size_t ModelCache::size() const {
    std::lock_guard guard(mutex_);
    return recent_.size();
}

namespace {

// Thrown from the progress callback at a diffusion step to leave transfer_motion early; caught in
// TransferService::run, never beyond it (common/diffusion stays unaware of cancellation).
struct TransferInterrupted {
    Status why;
};

}  // namespace

TransferService::TransferService(const Registry& registry, size_t cache_capacity,
                                 const std::optional<diffusion::BatchOptions>& batching)
    : cache_(registry, cache_capacity) {
    if (batching) batcher_ = std::make_unique<diffusion::StepBatcher>(*batching);
}

std::optional<diffusion::BatchStats> TransferService::batch_stats() const {
    if (!batcher_) return std::nullopt;
    return batcher_->stats();
}

Result<std::string> TransferService::run(const net::TransferRequest& request, std::string_view bvh,
                                         const RegistryEntry& from, const RegistryEntry& to,
                                         const TransferControl& control) {
    // The calling thread (a server worker, a remote worker's job) is not the one that read
    // --torch-threads: OpenMP gives a new thread its own default team (2 here) until its first
    // ATen op, and OpenBLAS would use that team for any GEMM before. Take the setting now.
    at::init_num_threads();
    diffusion::TransferOptions options;
    SB_ASSIGN_OR_RETURN(options.method, diffusion::parse_transfer_method(request.method));
    options.steps = static_cast<int>(request.steps);
    options.keyframes = static_cast<double>(request.keyframes);
    options.alpha = request.alpha;
    options.seed = static_cast<uint64_t>(request.seed);
    if (request.blend_frames) options.blend_frames = static_cast<int>(*request.blend_frames);
    if (request.keyframe_restyle) options.keyframe_restyle = *request.keyframe_restyle;
    if (request.content) options.content = *request.content;
    if (request.path_guidance) options.path_guidance = *request.path_guidance;
    if (request.renoise_time) options.renoise_time = *request.renoise_time;
    if (request.invert_time) options.invert_time = *request.invert_time;
    SB_RETURN_IF_ERROR(options.validate());

    // The limits first, from the header and a count of the frame lines: a motion over them is
    // refused before it is parsed and before any model loads (the server's loop has checked the
    // same already; a remote worker gets here first).
    // Both reads stop at the control's interruption (a deadline, the client gone) as the
    // diffusion steps do.
    motion::BvhReadOptions read;
    read.interrupted = control.interrupted;
    SB_ASSIGN_OR_RETURN(motion::BvhHeader header,
                        motion::read_bvh_header(bvh, "the motion sent", read));
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, cache_.layout(from));
    SB_RETURN_IF_ERROR(check_motion_limits(header, layout.fps, control.max_motion_seconds,
                                           control.max_transfer_frames));
    // On the source model's skeleton, or refused here: before the frame lines are parsed (a
    // parse of a large rig's motion costs what its joints do) and before any weights load.
    SB_RETURN_IF_ERROR(
        motion::check_header_skeleton(header, layout.skeleton,
                                      "model '" + from.style + "' v" + std::to_string(from.version))
            .with_prefix("the motion sent"));
    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::parse_bvh(bvh, "the motion sent", read));
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> source, cache_.get(from));
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> target, cache_.get(to));
    diffusion::StyleModel source_model{from.style, source->denoiser, &source->layout,
                                       &source->standardization};
    diffusion::StyleModel target_model{to.style, target->denoiser, &target->layout,
                                       &target->standardization};
    diffusion::TransferProgress at_each_step;
    if (control.interrupted) {
        at_each_step = [&control](std::string_view, int, int) {
            if (Status stop = control.interrupted(); !stop.ok()) throw TransferInterrupted{stop};
        };
    }
    Result<motion::Motion> output = Status::internal("transfer did not run");
    try {
        output = diffusion::transfer_motion(
            source_model, target_model, input, options, at_each_step,
            batcher_ ? batcher_->window_denoisers() : diffusion::WindowDenoiserFactory{});
    } catch (const TransferInterrupted& interrupted) {
        return interrupted.why;
    }
    if (!output.ok()) return output.status();
    return motion::format_bvh(*output);
}

}  // namespace sb::coord
