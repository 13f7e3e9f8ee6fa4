#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "common/net/protocol.h"
#include "common/util/status.h"

// Uploads in progress, staged under store/uploads/<id>/ (never visible as models):
//   plan.json                 what publish-begin declared (peer, style, sizes, SHA-256)
//   bundle/manifest.json, bundle/manifest.sig, bundle/weights.safetensors
//                             the stream manifest || sig || weights, split as it arrives
// The upload id is derived from (peer, declared sizes, SHA-256), so after a crash or a dropped
// connection the same publish-begin finds the staged bytes and "received" tells the peer where to
// continue. Chunks are written without fsync: the SHA-256 of the whole stream is checked at
// commit, and only then are the files fsynced and renamed into the registry. One upload per peer:
// a publish-begin for a different bundle discards the peer's earlier unfinished upload, which
// bounds the staging space to one bundle per registered site; set_max_total_bytes bounds the
// total.
namespace sb::coord {

struct UploadPlan {
    std::string upload;  // 32 hex digits
    std::string peer;
    net::PublishBeginRequest declared;
    std::string started;  // UTC time
};

struct StagedBundle {
    UploadPlan plan;
    std::filesystem::path bundle_dir;  // holds the three files, complete and digest-checked
};

class UploadArea {
public:
    explicit UploadArea(std::filesystem::path dir) : dir_(std::move(dir)) {}

    // Removes unfinished uploads older than `max_age` and directories that are not uploads.
    // Returns how many it removed.
    Result<int> clean(std::chrono::hours max_age);

    static std::string upload_id(std::string_view peer, const net::PublishBeginRequest& begin);

    // Bounds the staging area in total: a new upload whose declared size would bring the sum of
    // all unfinished uploads' declared sizes past `bytes` is refused (kUnavailable, naming
    // max_staging_bytes). Unbounded unless set.
    void set_max_total_bytes(uint64_t bytes) { max_total_bytes_ = bytes; }

    // Starts an upload, or finds the one already staged for the same declaration.
    Result<net::UploadReply> begin(const std::string& peer, const net::PublishBeginRequest& begin);
    // Writes a chunk at `offset`, which must be where the staged bytes end (a repeat of a chunk
    // already staged is acknowledged without writing).
    Result<net::UploadReply> write_chunk(const std::string& peer,
                                         const net::PublishChunkRequest& chunk,
                                         std::string_view bytes);
    // A complete upload whose SHA-256 matches the declaration. On a mismatch the upload is
    // discarded (its bytes cannot become right) and the error says to publish again.
    Result<StagedBundle> finish(const std::string& peer, const std::string& upload);
    // Whether `upload` is `peer`'s and staged complete, from its plan and file sizes (no digest
    // read): what finish() checks first, cheap enough for the server's loop. The same errors.
    Status check_complete(const std::string& peer, const std::string& upload) const;
    void discard(const std::string& upload);

    // Bytes staged so far for `plan`, contiguous from 0.
    uint64_t received(const UploadPlan& plan) const;

private:
    Result<UploadPlan> load_plan(const std::string& peer, const std::string& upload) const;
    std::filesystem::path upload_dir(const std::string& upload) const { return dir_ / upload; }

    std::filesystem::path dir_;
    uint64_t max_total_bytes_ = UINT64_MAX;  // bytes declared by all unfinished uploads
};

}  // namespace sb::coord
