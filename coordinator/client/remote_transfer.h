#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>

#include "common/net/protocol.h"
#include "common/util/status.h"

// The client's side of `coordinator transfer --connect tcp://HOST:PORT --key FILE
// --coordinator-key FILE`: sends a BVH motion to a coordinator and gets the transferred one back.
namespace sb::coord {

struct RemoteTransferOptions {
    std::string endpoint;                   // tcp://HOST:PORT
    std::filesystem::path key;              // this client's secret key file (keygen)
    std::filesystem::path coordinator_key;  // the coordinator's public key file (pinned)
    net::TransferRequest request;           // styles, method, steps, keyframes, alpha, seed
    std::chrono::milliseconds connect_timeout{10000};
    std::chrono::milliseconds timeout{600000};  // the transfer itself (long motions take minutes)
};

struct RemoteTransferResult {
    std::string bvh;           // the transferred motion
    int64_t from_version = 0;  // the model versions the coordinator used
    int64_t to_version = 0;
    int64_t audit_seq = 0;         // the coordinator's audit record of the request
    net::TransferReceipt receipt;  // signed by the coordinator, checked against `bvh`
};

// Reads nothing but the two key files; `bvh` is the motion's text. Errors are the coordinator's
// refusals (not-found style, busy, invalid motion) or transport failures with a clear message.
// The request asks for a receipt; a reply whose receipt is missing, not signed by the pinned
// coordinator key, or does not match the motion sent and returned is an error (kCorrupt) and
// its motion is not returned.
Result<RemoteTransferResult> remote_transfer(const RemoteTransferOptions& options,
                                             std::string_view bvh);

}  // namespace sb::coord
