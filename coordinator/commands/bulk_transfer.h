#pragma once

#include <cstdint>
#include <functional>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/diffusion/transfer.h"
#include "common/util/status.h"
#include "coordinator/commands/bulk_manifest.h"

// Bulk transfers: `coordinator transfer --store DIR --batch MANIFEST.csv [--shard I/N] --out DIR`
// restyles the rows of a manifest (coordinator/bulk_manifest.h) with the store's models, so that
// a Slurm job array or any process pool can split one archive over many processes.
//
// - Sharding: shard I of N (0-based) takes the rows whose index % N == I. Without --shard, the
//   shard comes from SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN (MIN 0 when unset) and
//   SLURM_ARRAY_TASK_COUNT, else it is 0/1 (every row). Shards share nothing but the output
//   directory, where their rows' files are disjoint.
// - Resumable: a row's output OUT/<output> is written atomically (temporary file, fsync, rename),
//   then its done-marker OUT/<output>.done (JSON: the output's size and SHA-256 and the row's job:
//   the input's SHA-256, both models' style, version and manifest SHA-256, and every transfer
//   option). A row is skipped when its marker describes the same job and the output on disk has
//   the marker's size and SHA-256; otherwise it is transferred again (a rerun after a kill, or
//   with other options or models). A killed shard leaves at most temporary files of its own rows,
//   which its next run removes.
// - A row's output is byte-identical to `coordinator transfer --store DIR --from A --to B
//   --motion IN --out OUT` with the same options: the same loading, transfer and BVH writer.
// - The models are loaded once per shard and kept in a least-recently-used cache of
//   `max_models` models (each style pair needs two), so rows that share styles share models.
// - A row that fails (missing input, malformed BVH, unknown style, models that cannot be
//   bridged) is reported with its reason and the other rows still run.
namespace sb::coord {

// Shard `index` of `count`, 0 <= index < count.
struct Shard {
    int64_t index = 0;
    int64_t count = 1;
};

// "I/N" with 0 <= I < N <= 1000000; InvalidArgument naming the text otherwise.
Result<Shard> parse_shard(std::string_view text);
// "I/N", as parse_shard reads it.
std::string shard_text(const Shard& shard);

// The shard of a Slurm array task from the environment (see above); nullopt when
// SLURM_ARRAY_TASK_ID is unset; InvalidArgument when the variables do not make a shard.
Result<std::optional<Shard>> shard_from_slurm_environment();

struct BulkTransferConfig {
    std::string store;    // model store root (holds models/)
    std::string out_dir;  // where outputs and done-markers go (created when missing)
    Shard shard;          // which rows this process runs
    // Method of rows whose manifest gives none.
    std::string method{diffusion::transfer_method_name(diffusion::TransferOptions{}.method)};
    int64_t version = 0;       // both models' version; 0 = latest
    int64_t from_version = 0;  // overrides version for the source model
    int64_t to_version = 0;    // overrides version for the target model
    int threads = 1;           // LibTorch intra-op threads (part of a row's job: the bytes
                               // may depend on it)
    int max_models = 8;        // loaded models kept at once, >= 2
    diffusion::TransferOptions options;  // steps, keyframes, alpha, ...; method comes from above
    // Called on the shard's thread after each row it ran (transferred or failed, its output and
    // marker written), with the number run so far. Empty: nothing.
    std::function<void(int64_t rows_run)> after_row;

    Status validate() const;
};

enum class RowOutcome {
    kTransferred,  // transferred and written in this run
    kSkipped,      // done before: output and marker match the row's job
    kFailed,       // could not be transferred; `reason` says why
    kNotRun,       // a stop was requested (SIGINT/SIGTERM) before its turn
};
std::string_view row_outcome_name(RowOutcome outcome);  // "transferred", "skipped", ...

struct BulkRowResult {
    int64_t index = 0;   // row index in the manifest
    int line = 0;        // manifest line
    std::string input;   // the manifest's input column
    std::string output;  // output file name in the output directory
    RowOutcome outcome = RowOutcome::kNotRun;
    std::string reason;  // why it failed (kFailed)
    double seconds = 0;  // transfer time (kTransferred)
};

struct BulkSummary {
    Shard shard;
    int64_t manifest_rows = 0;        // rows of the whole manifest
    std::vector<BulkRowResult> rows;  // this shard's rows, in manifest order
    int models_loaded = 0;            // model directories loaded by this run
    double seconds = 0;               // wall time of the run
    bool stopped = false;             // a stop signal ended the run early

    int64_t count(RowOutcome outcome) const;
};

// Runs this shard's rows of `manifest` (which must have no errors). Progress (rows done/total,
// rate, ETA) goes to stderr. Errors: InvalidArgument / IoError for the store or the output
// directory as a whole; a row's failure is a kFailed row, not an error.
Result<BulkSummary> run_bulk_transfer(const BulkTransferConfig& config,
                                      const BulkManifest& manifest);

// `coordinator transfer --batch` as a library call: the manifest file and the run's options.
struct BulkTransferOptions {
    std::string manifest_path;  // the CSV manifest (bulk_manifest.h)
    BulkTransferConfig config;  // store, output directory, shard, transfer options
};

struct BulkTransferReport {
    std::string manifest_path;                 // as given
    std::string out_dir;                       // config.out_dir
    std::vector<std::string> manifest_errors;  // every malformed line as file:line: reason;
                                               // when there is one, nothing ran
    std::string manifest_name;                 // how rows are named (manifest:line)
    BulkSummary summary;                       // the shard's rows (empty with manifest_errors)

    // Ok when every row of the shard is done; InvalidArgument for malformed manifest lines
    // ("listed above": the command prints manifest_errors first) or failed rows; Cancelled when
    // a stop signal ended the run (rerun the shard to finish).
    Status verdict() const;
};

// Reads and checks the manifest, then runs this shard's rows (run_bulk_transfer above). Errors:
// an unreadable manifest; those of run_bulk_transfer. Malformed lines and failed rows are
// reports (verdict() says so).
Result<BulkTransferReport> run_bulk_transfer(const BulkTransferOptions& options);
// The shard's summary: text (counts, then a "failed:" line per failed row) or one JSON object on
// one line (manifest, out, shard, shards, rows, shard_rows, a count per outcome, models_loaded,
// seconds, stopped, results: per row its row, line, input, output, status, reason, seconds).
void print(const BulkTransferReport& report, bool json, std::ostream& out = std::cout);

// Whether `coordinator transfer` arguments ask for a bulk transfer (--batch is among them).
bool is_bulk_transfer(const std::vector<std::string>& args);
// `coordinator transfer --batch ...`: parses the arguments, runs the shard, prints the summary
// (text, or one JSON object with --json) on stdout. Exit 0 when every row of the shard is done,
// 1 when a row failed or the manifest is malformed (every bad line named as file:line), 2 on a
// usage error. `after_row` becomes BulkTransferConfig::after_row: a program that embeds the
// command learns of each row there (the kill test's shard, tests/coordinator/bulk/
// pausing_shard_main.cpp, stops itself at a known row).
int bulk_transfer_command(const std::vector<std::string>& args,
                          std::function<void(int64_t rows_run)> after_row = {});

}  // namespace sb::coord
