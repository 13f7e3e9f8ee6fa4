#pragma once

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <string_view>

#include "common/diffusion/transfer.h"
#include "common/util/json.h"
#include "common/util/status.h"
#include "coordinator/commands/bulk_transfer.h"
#include "coordinator/store/model_store.h"

// The done-markers of bulk transfers (bulk_transfer.h): a row's job (everything the bytes of its
// output depend on), the marker written after the output, and the test a rerun makes to skip a
// row. The marker of OUT/<output> is OUT/<output>.done, one JSON object:
//   {"format": 1, "output", "bytes", "sha256" (of the output), "input" (the manifest's column),
//    "job": {input_sha256, from, to (style, version, manifest_sha256), the transfer options,
//            threads}}
namespace sb::coord::bulk {

// A model of the store as a row's job names it: where it is and which exact bundle it is.
struct ResolvedModel {
    StoredModel stored;
    std::string manifest_sha256;  // of manifest.json, which holds the weights' SHA-256
};

// Everything the bytes of a row's output depend on (given the code): what the done-marker keeps
// and a rerun compares.
json::Value job_json(const std::string& input_sha256, const ResolvedModel& from,
                     const ResolvedModel& to, diffusion::TransferMethod method,
                     const BulkTransferConfig& config);

// OUT/<output>.done for OUT/<output>.
std::filesystem::path marker_path(const std::filesystem::path& output);

// Why the row's output is not done yet, or nullopt when it is (marker of the same job, output of
// the marker's size and digest). The reason is for the log.
std::optional<std::string> not_done_reason(const std::filesystem::path& output,
                                           const json::Value& job);

// Writes the marker of `output_path`, whose bytes `output_text` were written before (a kill
// between the two costs one transfer again). `output_name` and `input_text` are the row's
// manifest columns. The marker is the owner's alone (0600), like the output.
Status write_done_marker(const std::filesystem::path& output_path, const std::string& output_name,
                         std::string_view output_text, const std::string& input_text,
                         const json::Value& job);

// Removes temporary files (util::temporary_sibling: "<name>.tmp.<pid>.<n>") of this shard's
// outputs and markers that a killed run left: those whose <name> is in `own_names` (output names)
// or is one of their markers. Other shards' files are never touched.
void remove_stale_temporaries(const std::filesystem::path& out_dir,
                              const std::set<std::string>& own_names);

}  // namespace sb::coord::bulk
