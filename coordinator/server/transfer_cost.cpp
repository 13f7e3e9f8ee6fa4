#include "coordinator/server/transfer_cost.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace sb::coord {

namespace {

// TransferOptions{}'s (common/diffusion/transfer.h): 0.4 guidance runs the null condition too,
// and windows overlap by a third of a clip. Kept here so that this file needs no LibTorch.
constexpr double kDefaultPathGuidance = 0.4;
constexpr int64_t kDefaultClipFrames = 150;

std::string number(double value, const char* format) {
    char text[48];
    std::snprintf(text, sizeof(text), format, value);
    return text;
}

}  // namespace

std::string TransferCost::describe() const {
    return std::to_string(steps) + " steps x " + std::to_string(windows) + " windows x " +
           std::to_string(rows) + " rows x " + number(parameters / 1e6, "%.2g") +
           " M parameters = " + number(units, "%.0f");
}

int64_t window_count(int64_t frames, int64_t clip_frames, int64_t min_overlap) {
    if (frames <= clip_frames) return 1;
    const int64_t stride = std::max<int64_t>(1, clip_frames - min_overlap);
    return 1 + (frames - clip_frames + stride - 1) / stride;
}

double transfer_parameters(const RegistryEntry& from, const RegistryEntry& to,
                           const std::vector<RegistryEntry>& bases) {
    auto bytes = [&bases](const RegistryEntry& model) {
        double total = static_cast<double>(model.weights_bytes);
        if (model.kind == "adapter") {
            for (const RegistryEntry& base : bases) {
                if (base.style == model.base) total += static_cast<double>(base.weights_bytes);
            }
        }
        return total;
    };
    return (bytes(from) + bytes(to)) / 4.0;
}

TransferCost estimate_transfer_cost(const net::TransferRequest& request,
                                    const motion::BvhHeader& header, double model_fps,
                                    int64_t clip_frames, double parameters) {
    TransferCost cost;
    cost.steps = request.steps;
    cost.frames = model_fps > 0
                      ? motion::resampled_frame_count(header.frame_lines, header.fps, model_fps)
                      : header.frame_lines;
    const int64_t clip = clip_frames > 1 ? clip_frames : kDefaultClipFrames;
    cost.windows = window_count(cost.frames, clip, std::max<int64_t>(1, clip / 3));
    const double guidance = request.path_guidance.value_or(kDefaultPathGuidance);
    cost.rows = std::min(cost.frames, clip) * (std::abs(guidance - 1.0) > 1e-12 ? 2 : 1);
    cost.parameters = parameters;
    cost.units = static_cast<double>(cost.steps) * static_cast<double>(cost.windows) *
                 static_cast<double>(cost.rows) * parameters / 1e9;
    return cost;
}

Status check_client_cost(const std::string& client, double held, const TransferCost& cost,
                         double max_cost_per_client) {
    const std::string bound = "max_cost_per_client = " + number(max_cost_per_client, "%.0f");
    if (cost.units > max_cost_per_client) {
        return Status::invalid_argument("this transfer's estimated cost (" + cost.describe() +
                                        ") is more than " + bound +
                                        "; send fewer steps or a shorter motion");
    }
    if (held + cost.units > max_cost_per_client) {
        return Status::unavailable("'" + client + "' already has transfers of estimated cost " +
                                   number(held, "%.0f") + " running or waiting; this one (" +
                                   cost.describe() + ") would pass " + bound +
                                   "; wait for one to finish");
    }
    return {};
}

}  // namespace sb::coord
