#include "coordinator/server/transfer_service.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>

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

// The length a BVH text declares ("Frames: N" times "Frame Time: T" after MOTION), read without
// parsing the rest, so a motion over the limit is refused before its megabytes are parsed.
// nullopt when the header is not there or not numbers (the parser then says what is wrong).
std::optional<double> declared_seconds(std::string_view bvh) {
    size_t motion = bvh.find("MOTION");
    if (motion == std::string_view::npos) return std::nullopt;
    std::string_view rest = bvh.substr(motion, 512);
    auto number_after = [&](std::string_view label) -> std::optional<double> {
        size_t at = rest.find(label);
        if (at == std::string_view::npos) return std::nullopt;
        std::string text(rest.substr(at + label.size(), 32));
        char* end = nullptr;
        double value = std::strtod(text.c_str(), &end);
        if (end == text.c_str() || !std::isfinite(value) || value < 0) return std::nullopt;
        return value;
    };
    std::optional<double> frames = number_after("Frames:");
    std::optional<double> frame_time = number_after("Frame Time:");
    if (!frames || !frame_time) return std::nullopt;
    return *frames * *frame_time;
}

std::string seconds_text(double seconds) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.1f", seconds);
    return text;
}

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
    if (request.path_guidance) options.path_guidance = *request.path_guidance;
    if (request.renoise_time) options.renoise_time = *request.renoise_time;
    if (request.invert_time) options.invert_time = *request.invert_time;
    SB_RETURN_IF_ERROR(options.validate());

    if (std::optional<double> declared = declared_seconds(bvh);
        declared && *declared > control.max_motion_seconds) {
        return Status::invalid_argument("the motion sent declares " + seconds_text(*declared) +
                                        " s, over the coordinator's limit max_motion_seconds = " +
                                        seconds_text(control.max_motion_seconds) +
                                        " s; send a shorter motion");
    }
    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::parse_bvh(bvh, "the motion sent"));
    const double seconds = input.fps > 0 ? input.frames() / input.fps : 0.0;
    if (seconds > control.max_motion_seconds) {
        return Status::invalid_argument(
            "the motion sent lasts " + seconds_text(seconds) + " s (" +
            std::to_string(input.frames()) + " frames at " + seconds_text(input.fps) +
            " fps), over the coordinator's limit max_motion_seconds = " +
            seconds_text(control.max_motion_seconds) + " s; send a shorter motion");
    }
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> source, cache_.get(from));
    SB_ASSIGN_OR_RETURN(std::shared_ptr<const model::LoadedModel> target, cache_.get(to));
    const double model_fps = source->layout.fps;
    const double resampled = std::ceil(seconds * model_fps);
    if (resampled > static_cast<double>(control.max_transfer_frames)) {
        return Status::invalid_argument(
            "the motion sent is " + std::to_string(static_cast<int64_t>(resampled)) +
            " frames at the models' " + seconds_text(model_fps) +
            " fps, over the coordinator's limit max_transfer_frames = " +
            std::to_string(control.max_transfer_frames) + "; send a shorter motion");
    }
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
