#include "coordinator/commands/bulk_transfer.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <set>
#include <utility>

#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "coordinator/commands/bulk_done_marker.h"
#include "coordinator/store/model_store.h"
#include "coordinator/store/withdrawals.h"

// Running a shard: plan its rows (done before, failing before any load, to transfer), then
// transfer them one by one with a cache of loaded models. The done-markers are in
// bulk_done_marker.cpp, the command line and the report in bulk_transfer_command.cpp.
namespace sb::coord {
namespace fs = std::filesystem;
namespace {

using bulk::ResolvedModel;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

// find_model once per (style, requested version): a shard's rows share a few styles.
class ModelResolver {
public:
    explicit ModelResolver(fs::path store) : store_(std::move(store)) {}

    Result<ResolvedModel> resolve(const std::string& style, int64_t version) {
        const auto key = std::make_pair(style, version);
        auto found = resolved_.find(key);
        if (found == resolved_.end()) found = resolved_.emplace(key, lookup(style, version)).first;
        return found->second;
    }

private:
    Result<ResolvedModel> lookup(const std::string& style, int64_t version) const {
        // Withdrawn versions and those of revoked sites are not used (as `serve` and a single
        // transfer): "latest" is the latest that may be, and a job's marker names it, so a row
        // done with a version withdrawn since is transferred again with the one now used.
        SB_ASSIGN_OR_RETURN(StoredModel stored, find_available_model(store_, style, version));
        SB_ASSIGN_OR_RETURN(std::string digest,
                            util::sha256_file_hex(stored.dir / "manifest.json"));
        return ResolvedModel{std::move(stored), std::move(digest)};
    }

    fs::path store_;
    std::map<std::pair<std::string, int64_t>, Result<ResolvedModel>> resolved_;
};

// Loaded models by directory, the least recently used dropped beyond `capacity`. A directory
// that failed to load fails again without a second read. Single-threaded (one shard, one loop).
class ModelLru {
public:
    explicit ModelLru(size_t capacity) : capacity_(capacity) {}

    Result<std::shared_ptr<const model::LoadedModel>> get(const ResolvedModel& resolved) {
        const std::string key = resolved.stored.dir.string();
        for (auto it = recent_.begin(); it != recent_.end(); ++it) {
            if (it->first == key) {
                recent_.splice(recent_.begin(), recent_, it);
                return it->second;
            }
        }
        if (const auto failed = failures_.find(key); failed != failures_.end()) {
            return failed->second;
        }
        auto loaded = load(resolved);
        if (!loaded.ok()) {
            failures_.emplace(key, loaded.status());
            return loaded.status();
        }
        ++loads_;
        recent_.emplace_front(key, std::move(*loaded));
        if (recent_.size() > capacity_) recent_.pop_back();
        return recent_.front().second;
    }

    int loads() const { return loads_; }

private:
    static Result<std::shared_ptr<const model::LoadedModel>> load(const ResolvedModel& resolved) {
        const StoredModel& stored = resolved.stored;
        SB_ASSIGN_OR_RETURN(
            model::LoadedModel loaded,
            model::load_model_dir(stored.dir, [models = coord::models_dir_of(stored.dir)](
                                                  const model::AdapterRecord& r) {
                return coord::find_base_dir(models, r.base, r.base_sha256);
            }));
        if (loaded.manifest.style != stored.style) {
            return Status::corrupt(stored.dir.string() + ": manifest says style '" +
                                   loaded.manifest.style + "', but the store files it under '" +
                                   stored.style + "'");
        }
        spdlog::debug("loaded {} v{} from {}", stored.style, stored.version, stored.dir.string());
        return std::make_shared<const model::LoadedModel>(std::move(loaded));
    }

    size_t capacity_;
    std::list<std::pair<std::string, std::shared_ptr<const model::LoadedModel>>> recent_;
    std::map<std::string, Status> failures_;
    int loads_ = 0;
};

// A row of this shard between planning and running.
struct PlannedRow {
    const ManifestRow* row = nullptr;
    BulkRowResult* result = nullptr;
    diffusion::TransferMethod method = diffusion::TransferMethod::kKmcg;
    ResolvedModel from;
    ResolvedModel to;
    json::Value job;
};

Status transfer_row(const PlannedRow& plan, const BulkTransferConfig& config, ModelLru* models,
                    const fs::path& out_dir) {
    // The input's bounds and skeleton from its header, before its frame lines or any weights.
    SB_RETURN_IF_ERROR(read_transfer_header(plan.row->input, plan.from.stored).status());
    SB_ASSIGN_OR_RETURN(auto source, models->get(plan.from));
    SB_ASSIGN_OR_RETURN(auto target, models->get(plan.to));
    SB_ASSIGN_OR_RETURN(motion::Motion input, motion::read_bvh(plan.row->input));
    diffusion::TransferOptions options = config.options;
    options.method = plan.method;
    SB_ASSIGN_OR_RETURN(
        motion::Motion output,
        diffusion::transfer_motion(diffusion::style_model(*source), diffusion::style_model(*target),
                                   input, options));
    const fs::path output_path = out_dir / plan.row->output;
    // The single transfer's writer (motion::write_bvh) is format_bvh + write_file_atomic.
    auto text = motion::format_bvh(output);
    if (!text.ok()) return text.status().with_prefix(output_path.string());
    // Restyled motions, and markers naming their inputs: the owner's alone, on shared storage too.
    SB_RETURN_IF_ERROR(util::write_file_atomic(output_path, *text, util::FileAccess::kOwnerOnly));

    // The marker comes after the output: a kill between the two costs one transfer again.
    return bulk::write_done_marker(output_path, plan.row->output, *text, plan.row->input_text,
                                   plan.job);
}

}  // namespace

std::string shard_text(const Shard& shard) {
    return std::to_string(shard.index) + "/" + std::to_string(shard.count);
}

Status BulkTransferConfig::validate() const {
    if (store.empty()) return Status::invalid_argument("--batch needs --store DIR (the models)");
    if (out_dir.empty()) {
        return Status::invalid_argument("--batch needs --out DIR (the outputs' directory)");
    }
    if (shard.count < 1 || shard.index < 0 || shard.index >= shard.count) {
        return Status::invalid_argument("shard " + shard_text(shard) + " is not I/N, 0 <= I < N");
    }
    if (max_models < 2) {
        return Status::invalid_argument(
            "--max-models must be at least 2 (a row needs its source "
            "and its target model)");
    }
    SB_RETURN_IF_ERROR(diffusion::parse_transfer_method(method).status());
    return options.validate();
}

std::string_view row_outcome_name(RowOutcome outcome) {
    switch (outcome) {
        case RowOutcome::kTransferred:
            return "transferred";
        case RowOutcome::kSkipped:
            return "skipped";
        case RowOutcome::kFailed:
            return "failed";
        case RowOutcome::kNotRun:
            return "not_run";
    }
    return "unknown";
}

int64_t BulkSummary::count(RowOutcome outcome) const {
    int64_t n = 0;
    for (const auto& row : rows) n += row.outcome == outcome ? 1 : 0;
    return n;
}

Result<BulkSummary> run_bulk_transfer(const BulkTransferConfig& config,
                                      const BulkManifest& manifest) {
    if (!manifest.errors.empty()) {
        return Status::invalid_argument(manifest.errors.front());
    }
    const auto start = Clock::now();
    at::set_num_threads(config.threads);
    const fs::path out_dir = config.out_dir;
    std::error_code ec;
    if (fs::exists(out_dir, ec) && !fs::is_directory(out_dir, ec)) {
        return Status::invalid_argument(out_dir.string() +
                                        ": --out is a file; --batch writes into a directory");
    }
    SB_RETURN_IF_ERROR(util::ensure_directory(out_dir));
    if (!fs::is_directory(fs::path(config.store) / "models", ec)) {
        return Status::not_found(config.store +
                                 ": no models/ directory (is --store a coordinator "
                                 "store or a model store?)");
    }

    BulkSummary summary;
    summary.shard = config.shard;
    summary.manifest_rows = static_cast<int64_t>(manifest.rows.size());
    std::vector<const ManifestRow*> own;
    for (const auto& row : manifest.rows) {
        if (row.index % config.shard.count == config.shard.index) own.push_back(&row);
    }
    summary.rows.resize(own.size());

    // Plan: which rows are done already, which fail before any model is loaded.
    ModelResolver resolver(config.store);
    const int64_t from_version = config.from_version != 0 ? config.from_version : config.version;
    const int64_t to_version = config.to_version != 0 ? config.to_version : config.version;
    std::set<std::string> own_names;
    std::vector<PlannedRow> to_run;
    for (size_t i = 0; i < own.size(); ++i) {
        const ManifestRow& row = *own[i];
        BulkRowResult& result = summary.rows[i];
        result.index = row.index;
        result.line = row.line;
        result.input = row.input_text;
        result.output = row.output;
        own_names.insert(row.output);
        auto fail = [&](const Status& status) {
            result.outcome = RowOutcome::kFailed;
            result.reason = status.message();
            spdlog::warn("{}:{} (row {}, {}): failed: {}", manifest.name, row.line, row.index,
                         row.input_text, status.message());
        };
        const auto method =
            diffusion::parse_transfer_method(row.method.empty() ? config.method : row.method);
        if (!fs::is_regular_file(row.input, ec)) {
            fail(Status::not_found(row.input.string() +
                                   ": no such file (a relative input is relative to the "
                                   "manifest's directory)"));
            continue;
        }
        auto input_digest = util::sha256_file_hex(row.input);
        if (!input_digest.ok()) {
            fail(input_digest.status());
            continue;
        }
        auto from = resolver.resolve(row.from_style, from_version);
        auto to = resolver.resolve(row.to_style, to_version);
        if (!from.ok() || !to.ok()) {
            fail(!from.ok() ? from.status() : to.status());
            continue;
        }
        json::Value job = bulk::job_json(*input_digest, *from, *to, *method, config);
        const auto not_done = bulk::not_done_reason(out_dir / row.output, job);
        if (!not_done) {
            result.outcome = RowOutcome::kSkipped;
            continue;
        }
        spdlog::debug("row {} ({}:{}): to transfer: {}", row.index, manifest.name, row.line,
                      *not_done);
        to_run.push_back(PlannedRow{&row, &result, *method, *from, *to, std::move(job)});
    }
    bulk::remove_stale_temporaries(out_dir, own_names);

    const std::string label = "shard " + shard_text(config.shard);
    spdlog::info(
        "{}: {} of {} rows of {} ({} done before, {} failed before loading, {} to "
        "transfer) into {}",
        label, own.size(), manifest.rows.size(), manifest.name, summary.count(RowOutcome::kSkipped),
        summary.count(RowOutcome::kFailed), to_run.size(), out_dir.string());

    ModelLru models(static_cast<size_t>(config.max_models));
    // "shard 1/4 rows 3/10 (30%) | 0.52 rows/s | ETA 13.4s"
    util::ProgressMeter meter(label + " rows", static_cast<int64_t>(to_run.size()), "rows");
    int64_t processed = 0;
    int64_t failed = 0;
    for (const PlannedRow& plan : to_run) {
        if (util::stop_requested()) {
            summary.stopped = true;
            break;
        }
        const auto row_start = Clock::now();
        Status status;
        try {
            status = transfer_row(plan, config, &models, out_dir);
        } catch (const std::exception& e) {
            // A broken invariant in one row (a LibTorch check) must not lose the others.
            status = Status::internal(e.what());
        }
        plan.result->seconds = seconds_since(row_start);
        if (status.ok()) {
            plan.result->outcome = RowOutcome::kTransferred;
        } else {
            ++failed;
            plan.result->outcome = RowOutcome::kFailed;
            plan.result->reason = status.message();
            spdlog::warn("{}:{} (row {}, {}): failed: {}", manifest.name, plan.row->line,
                         plan.row->index, plan.row->input_text, status.message());
        }
        ++processed;
        // fmt rather than "(" + std::to_string(failed) + ...: GCC 12 -O3 takes that for an
        // overflowing memcpy here (-Wstringop-overflow, a false positive).
        meter.update(processed, failed > 0 ? fmt::format("({} failed)", failed) : std::string());
        if (config.after_row) config.after_row(processed);
    }
    summary.models_loaded = models.loads();
    summary.seconds = seconds_since(start);
    return summary;
}

Result<BulkTransferReport> run_bulk_transfer(const BulkTransferOptions& options) {
    BulkTransferReport report;
    report.manifest_path = options.manifest_path;
    report.out_dir = options.config.out_dir;
    SB_ASSIGN_OR_RETURN(BulkManifest manifest, read_bulk_manifest(options.manifest_path));
    report.manifest_name = manifest.name;
    report.manifest_errors = manifest.errors;
    if (!report.manifest_errors.empty()) return report;
    SB_ASSIGN_OR_RETURN(report.summary, run_bulk_transfer(options.config, manifest));
    return report;
}

}  // namespace sb::coord
