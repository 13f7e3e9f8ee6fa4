#include "coordinator/server/limits.h"

#include <cstdio>
#include <string>

namespace sb::coord {

namespace {

std::string one_decimal(double value) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.1f", value);
    return text;
}

}  // namespace

Status check_motion_limits(const motion::BvhHeader& header, double model_fps,
                           double max_motion_seconds, int64_t max_transfer_frames) {
    const std::string what =
        std::to_string(header.frame_lines) + " frames at " + one_decimal(header.fps) + " fps";
    if (header.seconds() > max_motion_seconds) {
        return Status::invalid_argument(
            "the motion sent lasts " + one_decimal(header.seconds()) + " s (" + what +
            "), over the coordinator's limit max_motion_seconds = " +
            one_decimal(max_motion_seconds) + " s; send a shorter motion");
    }
    if (model_fps <= 0) return {};
    const int64_t resampled =
        motion::resampled_frame_count(header.frame_lines, header.fps, model_fps);
    if (resampled > max_transfer_frames) {
        return Status::invalid_argument(
            "the motion sent is " + std::to_string(resampled) + " frames at the models' " +
            one_decimal(model_fps) + " fps (" + what +
            "), over the coordinator's limit max_transfer_frames = " +
            std::to_string(max_transfer_frames) + "; send a shorter motion");
    }
    return {};
}

Status check_site_quota(const std::string& site, const SiteUsage& usage, uint64_t adding_bytes,
                        const ServerLimits& limits) {
    if (usage.versions >= limits.max_versions_per_site) {
        return Status::permission_denied(
            "site '" + site + "' has " + std::to_string(usage.versions) +
            " versions in the registry, its quota max_versions_per_site = " +
            std::to_string(limits.max_versions_per_site) +
            "; ask the coordinator's operator to remove old versions or raise the quota");
    }
    if (adding_bytes > limits.max_bytes_per_site ||
        usage.weights_bytes > limits.max_bytes_per_site - adding_bytes) {
        return Status::permission_denied(
            "site '" + site + "' has " + std::to_string(usage.weights_bytes) +
            " weights bytes in the registry and this bundle adds " + std::to_string(adding_bytes) +
            ", over its quota max_bytes_per_site = " + std::to_string(limits.max_bytes_per_site) +
            "; ask the coordinator's operator to remove old versions or raise the quota");
    }
    return {};
}

Status ServerLimits::validate() const {
    if (max_message_bytes < net::kMaxHeaderBytes || max_message_bytes > net::kMaxMessageBytes) {
        return Status::invalid_argument("max_message_bytes must be in [" +
                                        std::to_string(net::kMaxHeaderBytes) + ", " +
                                        std::to_string(net::kMaxMessageBytes) + "]");
    }
    if (max_unread_bytes < max_message_bytes) {
        return Status::invalid_argument("max_unread_bytes must be >= max_message_bytes (" +
                                        std::to_string(max_message_bytes) +
                                        "): a connection must be able to send one whole message");
    }
    if (max_unread_bytes_total < max_unread_bytes) {
        return Status::invalid_argument("max_unread_bytes_total must be >= max_unread_bytes");
    }
    if (max_connections_per_key < 1) {
        return Status::invalid_argument("max_connections_per_key must be >= 1");
    }
    if (first_message_timeout.count() < 1) {
        return Status::invalid_argument("first_message_timeout must be >= 1 ms");
    }
    if (refusal_summary_interval.count() < 1) {
        return Status::invalid_argument("refusal_summary_interval must be >= 1 ms");
    }
    if (!(rate_limit_per_second > 0) || rate_limit_per_second > 1e6) {
        return Status::invalid_argument("rate_limit_per_second must be in (0, 1000000]");
    }
    if (rate_limit_burst < 1) return Status::invalid_argument("rate_limit_burst must be >= 1");
    if (request_summary_interval.count() < 1) {
        return Status::invalid_argument("request_summary_interval must be >= 1 ms");
    }
    if (!(max_motion_seconds > 0))
        return Status::invalid_argument("max_motion_seconds must be > 0");
    if (max_transfer_frames < 1)
        return Status::invalid_argument("max_transfer_frames must be >= 1");
    if (transfer_deadline.count() < 1) {
        return Status::invalid_argument("transfer_deadline must be >= 1 ms");
    }
    if (upload_sweep_interval.count() < 1) {
        return Status::invalid_argument("upload_sweep_interval must be >= 1 ms");
    }
    if (max_staging_bytes < 1) return Status::invalid_argument("max_staging_bytes must be >= 1");
    if (max_queued_commits < 1) return Status::invalid_argument("max_queued_commits must be >= 1");
    if (max_versions_per_site < 1) {
        return Status::invalid_argument("max_versions_per_site must be >= 1");
    }
    if (max_bytes_per_site < 1) return Status::invalid_argument("max_bytes_per_site must be >= 1");
    if (worker_grace.count() < 0) return Status::invalid_argument("worker_grace must be >= 0 ms");
    if (!(worker_recheck_share >= 0.0 && worker_recheck_share <= 1.0)) {
        return Status::invalid_argument("worker_recheck_share must be in [0, 1]");
    }
    if (max_transfers_per_client < 1) {
        return Status::invalid_argument("max_transfers_per_client must be >= 1");
    }
    if (max_cost_per_client < 1)
        return Status::invalid_argument("max_cost_per_client must be >= 1");
    return {};
}

}  // namespace sb::coord
