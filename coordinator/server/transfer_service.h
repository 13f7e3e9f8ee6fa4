#pragma once

#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>

#include "common/diffusion/batched_steps.h"
#include "common/model/model_dir.h"
#include "common/motion/features.h"
#include "common/net/protocol.h"
#include "common/util/status.h"
#include "coordinator/server/limits.h"
#include "coordinator/store/registry.h"

// Remote transfers on the coordinator: what `coordinator serve` runs on its worker threads for a
// client's transfer request, over a bounded cache of loaded models.
namespace sb::coord {

// Loaded models by (style, version), least recently used evicted beyond `capacity`. A model being
// loaded by one thread is waited for, not loaded twice. Thread-safe.
class ModelCache {
public:
    ModelCache(const Registry& registry, size_t capacity)
        : registry_(registry), capacity_(capacity) {}

    Result<std::shared_ptr<const model::LoadedModel>> get(const RegistryEntry& entry);
    // The feature layout of `entry` (skeleton, frame rate): the loaded model's, or read from its
    // manifest without loading its weights (model_layout).
    Result<motion::FeatureLayout> layout(const RegistryEntry& entry) const;
    size_t size() const;

private:
    using Key = std::pair<std::string, int64_t>;
    struct Slot {
        std::shared_ptr<const model::LoadedModel> model;  // null while loading
        bool loading = false;
    };
    const Registry& registry_;
    size_t capacity_;
    mutable std::mutex mutex_;
    std::condition_variable loaded_;
    std::map<Key, Slot> slots_;
    std::list<Key> recent_;  // most recent first
};

class TransferService {
public:
    // batching: when set, the transfers running at the same time (on the callers' threads) step
    // their models together on one batching thread (diffusion/batched_steps.h); without, each
    // runs alone on its caller's thread. Outputs agree within float rounding either way.
    TransferService(const Registry& registry, size_t cache_capacity,
                    const std::optional<diffusion::BatchOptions>& batching = std::nullopt);

    // The server's TransferHandler: refuses a motion over control.max_motion_seconds or (once
    // resampled to the source model's rate) control.max_transfer_frames from its BVH header and
    // a count of its frame lines (check_motion_limits), and a motion whose hierarchy is not the
    // source model's skeleton (motion::check_header_skeleton), before parsing it or loading a
    // model's weights; then parses it, loads (or reuses) both models and runs
    // diffusion::transfer_motion, calling control.interrupted at every diffusion step, and
    // returns the BVH text of the result. Thread-safe; with batching the calling thread waits
    // for the batching thread at each model call (so run as many callers as transfers to batch).
    Result<std::string> run(const net::TransferRequest& request, std::string_view bvh,
                            const RegistryEntry& from, const RegistryEntry& to,
                            const TransferControl& control = {});

    const ModelCache& cache() const { return cache_; }
    // The batcher's counts, or nullopt when batching is off.
    std::optional<diffusion::BatchStats> batch_stats() const;

private:
    ModelCache cache_;
    std::unique_ptr<diffusion::StepBatcher> batcher_;  // null: batching off
};

}  // namespace sb::coord
