#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/crypto/ed25519.h"
#include "common/motion/motion_size.h"
#include "common/net/protocol.h"
#include "coordinator/store/registry.h"

namespace sb::coord {

// A transfer the server accepted (and recorded), waiting for or running on one of the
// coordinator's threads or on a worker (broker.h).
struct TransferJob {
    std::string routing_id;
    uint64_t request_id = 0;
    std::string peer;
    net::TransferRequest request;
    std::string bvh;
    RegistryEntry from;
    RegistryEntry to;
    int64_t audit_seq = 0;
    int source_fd = -1;                            // the client's connection
    std::shared_ptr<std::atomic<bool>> cancelled;  // set when that connection drops
    // When it must be done by; unset: transfer_deadline from when a thread starts it. A job the
    // broker hands back (its worker died) keeps the deadline it had.
    std::chrono::steady_clock::time_point deadline{};
    // The bases `from` and `to` adapt (none for independent models, one for a shared base): a
    // worker may fetch them too.
    std::vector<RegistryEntry> bases;
    // What the loop read of the motion before accepting it (motion_size.h: the hierarchy, frame
    // lines and rate) and the source model's frame rate (0: unknown), against which a worker's
    // result is checked (broker.h): the same joints, the frames a transfer yields.
    motion::BvhHeader motion_header{};
    double model_fps = 0;
    double cost = 0;  // estimated (transfer_cost.h), counted in its client's share while it lives
    // Set when the coordinator re-runs a worker's result to check it (broker.h): the worker that
    // returned it, its registered key and the SHA-256 of its bytes. The client gets the
    // coordinator's bytes, named as the worker's result when they are the same; a mismatch
    // revokes the worker.
    std::string check_worker{};
    bundle::Ed25519PublicKey check_worker_key{};
    std::string check_sha256{};
    std::string check_worker_signature{};  // its signature of the result (statements.h)
};

}  // namespace sb::coord
