#include "coordinator/server/limits.h"

#include <string>

namespace sb::coord {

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
    if (refusal_summary_interval.count() < 1) {
        return Status::invalid_argument("refusal_summary_interval must be >= 1 ms");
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
    if (max_transfers_per_client < 1) {
        return Status::invalid_argument("max_transfers_per_client must be >= 1");
    }
    return {};
}

}  // namespace sb::coord
