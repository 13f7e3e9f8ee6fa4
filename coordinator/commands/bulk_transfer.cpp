#include "coordinator/commands/bulk_transfer.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <list>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <utility>

#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "coordinator/commands/transfer_flags.h"
#include "coordinator/store/model_store.h"
#include "coordinator/store/withdrawals.h"

namespace sb::coord {
namespace fs = std::filesystem;
namespace {

constexpr int64_t kMarkerFormat = 1;
constexpr int64_t kMaxShards = 1000000;
constexpr uint64_t kMaxMarkerBytes = uint64_t{1} << 20;
constexpr std::string_view kMarkerSuffix = ".done";

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

Result<int64_t> parse_int(std::string_view text, std::string_view what) {
    int64_t value = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (text.empty() || ec != std::errc() || ptr != text.data() + text.size()) {
        return Status::invalid_argument(std::string(what) + ": expected an integer, got '" +
                                        std::string(text) + "'");
    }
    return value;
}

// A model of the store as a row's job names it: where it is and which exact bundle it is.
struct ResolvedModel {
    StoredModel stored;
    std::string manifest_sha256;  // of manifest.json, which holds the weights' SHA-256
};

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

json::Value model_json(const ResolvedModel& m) {
    json::Object o;
    o["style"] = m.stored.style;
    o["version"] = m.stored.version;
    o["manifest_sha256"] = m.manifest_sha256;
    return o;
}

// Everything the bytes of a row's output depend on (given the code): what the done-marker keeps
// and a rerun compares.
json::Value job_json(const std::string& input_sha256, const ResolvedModel& from,
                     const ResolvedModel& to, diffusion::TransferMethod method,
                     const BulkTransferConfig& config) {
    const diffusion::TransferOptions& options = config.options;
    json::Object o;
    o["input_sha256"] = input_sha256;
    o["from"] = model_json(from);
    o["to"] = model_json(to);
    o["method"] = std::string(diffusion::transfer_method_name(method));
    o["steps"] = options.steps;
    o["keyframes"] = options.keyframes;
    o["min_gap"] = options.min_gap;
    o["alpha"] = options.alpha;
    o["blend_frames"] = options.blend_frames;
    o["keyframe_restyle"] = options.keyframe_restyle;
    o["content"] = options.content;
    o["renoise_time"] = options.renoise_time;
    o["invert_time"] = options.invert_time;
    o["path_guidance"] = options.path_guidance;
    o["measurement_noise"] =
        std::string(diffusion::measurement_noise_name(options.measurement_noise));
    o["seed"] = static_cast<int64_t>(options.seed);
    o["window_overlap"] = options.window_overlap;
    o["threads"] = config.threads;
    return o;
}

fs::path marker_path(const fs::path& output) {
    fs::path marker = output;
    marker += kMarkerSuffix;
    return marker;
}

// Why the row's output is not done yet, or nullopt when it is (marker of the same job, output of
// the marker's size and digest). The reason is for the log.
std::optional<std::string> not_done_reason(const fs::path& output, const json::Value& job) {
    const fs::path marker = marker_path(output);
    std::error_code ec;
    if (!fs::exists(marker, ec)) return "no done-marker";
    auto text = util::read_file(marker, kMaxMarkerBytes);
    if (!text.ok()) return text.status().message();
    auto parsed = json::parse(*text);
    if (!parsed.ok() || !parsed->is_object()) return marker.string() + ": not a done-marker";
    const json::Object& o = parsed->as_object();
    const auto format = json::get_int(o, "format", 1, INT32_MAX);
    if (!format.ok() || *format != kMarkerFormat) return marker.string() + ": another format";
    const json::Value* recorded = parsed->find("job");
    if (recorded == nullptr || *recorded != job) {
        return "done before for another input, model or option";
    }
    const auto bytes = json::get_int(o, "bytes", 0, INT64_MAX);
    const auto digest = json::get_string(o, "sha256", 64);
    if (!bytes.ok() || !digest.ok()) return marker.string() + ": no bytes or sha256";
    const auto size = fs::file_size(output, ec);
    if (ec) return output.string() + ": missing";
    if (static_cast<int64_t>(size) != *bytes) return output.string() + ": size differs from marker";
    const auto actual = util::sha256_file_hex(output);
    if (!actual.ok() || *actual != *digest)
        return output.string() + ": SHA-256 differs from marker";
    return std::nullopt;
}

// Removes temporary files (util::temporary_sibling: "<name>.tmp.<pid>.<n>") of this shard's
// outputs and markers that a killed run left. Other shards' files are never touched.
void remove_stale_temporaries(const fs::path& out_dir, const std::set<std::string>& own_names) {
    std::error_code ec;
    for (fs::directory_iterator it(out_dir, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        const size_t tmp = name.rfind(".tmp.");
        if (tmp == std::string::npos) continue;
        const std::string base = name.substr(0, tmp);
        const bool own = own_names.contains(base) ||
                         (base.ends_with(kMarkerSuffix) &&
                          own_names.contains(base.substr(0, base.size() - kMarkerSuffix.size())));
        if (!own) continue;
        std::error_code remove_ec;
        fs::remove(it->path(), remove_ec);
        if (remove_ec) {
            spdlog::warn("{}: cannot remove a killed run's temporary file: {}", it->path().string(),
                         remove_ec.message());
        } else {
            spdlog::info("removed {} (left by a killed run)", it->path().string());
        }
    }
}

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

    json::Object marker;
    marker["format"] = kMarkerFormat;
    marker["output"] = plan.row->output;
    marker["bytes"] = static_cast<int64_t>(text->size());
    marker["sha256"] = util::sha256_hex(*text);
    marker["input"] = plan.row->input_text;
    marker["job"] = plan.job;
    // The marker comes after the output: a kill between the two costs one transfer again.
    return util::write_file_atomic(marker_path(output_path), json::dump_pretty(marker) + "\n",
                                   util::FileAccess::kOwnerOnly);
}

std::string shard_text(const Shard& shard) {
    return std::to_string(shard.index) + "/" + std::to_string(shard.count);
}

}  // namespace

Result<Shard> parse_shard(std::string_view text) {
    const size_t slash = text.find('/');
    const auto usage = [&](const std::string& cause) {
        return Status::invalid_argument("--shard '" + std::string(text) + "': " + cause +
                                        " (I/N, 0-based: --shard 0/4 .. --shard 3/4)");
    };
    if (slash == std::string_view::npos) return usage("no '/'");
    auto index = parse_int(text.substr(0, slash), "shard index");
    auto count = parse_int(text.substr(slash + 1), "shard count");
    if (!index.ok()) return usage(index.status().message());
    if (!count.ok()) return usage(count.status().message());
    if (*count < 1 || *count > kMaxShards) {
        return usage("the count must be 1.." + std::to_string(kMaxShards));
    }
    if (*index < 0 || *index >= *count) {
        return usage("the index must be 0.." + std::to_string(*count - 1));
    }
    return Shard{*index, *count};
}

Result<std::optional<Shard>> shard_from_slurm_environment() {
    const char* id_text = std::getenv("SLURM_ARRAY_TASK_ID");
    if (id_text == nullptr) return std::optional<Shard>{};
    const char* count_text = std::getenv("SLURM_ARRAY_TASK_COUNT");
    const char* min_text = std::getenv("SLURM_ARRAY_TASK_MIN");
    if (count_text == nullptr) {
        return Status::invalid_argument(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not (an old Slurm?): give "
            "--shard $SLURM_ARRAY_TASK_ID/N");
    }
    SB_ASSIGN_OR_RETURN(int64_t id, parse_int(id_text, "SLURM_ARRAY_TASK_ID"));
    SB_ASSIGN_OR_RETURN(int64_t count, parse_int(count_text, "SLURM_ARRAY_TASK_COUNT"));
    int64_t min = 0;
    if (min_text != nullptr) {
        SB_ASSIGN_OR_RETURN(min, parse_int(min_text, "SLURM_ARRAY_TASK_MIN"));
    }
    const int64_t index = id - min;
    if (count < 1 || count > kMaxShards || index < 0 || index >= count) {
        return Status::invalid_argument(
            "SLURM_ARRAY_TASK_ID=" + std::string(id_text) + " with SLURM_ARRAY_TASK_MIN=" +
            std::to_string(min) + " and SLURM_ARRAY_TASK_COUNT=" + std::string(count_text) +
            " is not shard 0..COUNT-1 (use --array=0-N without a step, or give --shard I/N)");
    }
    return std::optional<Shard>(Shard{index, count});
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
        json::Value job = job_json(*input_digest, *from, *to, *method, config);
        const auto not_done = not_done_reason(out_dir / row.output, job);
        if (!not_done) {
            result.outcome = RowOutcome::kSkipped;
            continue;
        }
        spdlog::debug("row {} ({}:{}): to transfer: {}", row.index, manifest.name, row.line,
                      *not_done);
        to_run.push_back(PlannedRow{&row, &result, *method, *from, *to, std::move(job)});
    }
    remove_stale_temporaries(out_dir, own_names);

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
        meter.update(processed, failed > 0 ? "(" + std::to_string(failed) + " failed)" : "");
    }
    summary.models_loaded = models.loads();
    summary.seconds = seconds_since(start);
    return summary;
}

bool is_bulk_transfer(const std::vector<std::string>& args) {
    for (const auto& arg : args) {
        if (arg == "--batch" || arg.starts_with("--batch=")) return true;
    }
    return false;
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

Status BulkTransferReport::verdict() const {
    if (!manifest_errors.empty()) {
        return Status::invalid_argument(manifest_path + ": " +
                                        std::to_string(manifest_errors.size()) +
                                        " malformed line(s), listed above; fix them and rerun "
                                        "(nothing was transferred)");
    }
    if (summary.stopped) {
        return Status::cancelled("shard " + shard_text(summary.shard) +
                                 ": stopped by a signal with " +
                                 std::to_string(summary.count(RowOutcome::kNotRun)) +
                                 " rows not run; rerun the shard to finish them");
    }
    const int64_t failed = summary.count(RowOutcome::kFailed);
    if (failed > 0) {
        return Status::invalid_argument(
            "shard " + shard_text(summary.shard) + ": " + std::to_string(failed) + " of " +
            std::to_string(summary.rows.size()) +
            " rows failed (see the summary); fix them and rerun the shard: its done rows are "
            "skipped");
    }
    return {};
}

void print(const BulkTransferReport& report, bool json, std::ostream& out) {
    const BulkSummary& summary = report.summary;
    if (json) {
        json::Object o;
        o["manifest"] = report.manifest_name;
        o["out"] = report.out_dir;
        o["shard"] = summary.shard.index;
        o["shards"] = summary.shard.count;
        o["rows"] = summary.manifest_rows;
        o["shard_rows"] = static_cast<int64_t>(summary.rows.size());
        for (RowOutcome outcome : {RowOutcome::kTransferred, RowOutcome::kSkipped,
                                   RowOutcome::kFailed, RowOutcome::kNotRun}) {
            o[std::string(row_outcome_name(outcome))] = summary.count(outcome);
        }
        o["models_loaded"] = summary.models_loaded;
        o["seconds"] = summary.seconds;
        o["stopped"] = summary.stopped;
        json::Array results;
        for (const auto& row : summary.rows) {
            json::Object r;
            r["row"] = row.index;
            r["line"] = row.line;
            r["input"] = row.input;
            r["output"] = row.output;
            r["status"] = std::string(row_outcome_name(row.outcome));
            if (!row.reason.empty()) r["reason"] = row.reason;
            if (row.outcome == RowOutcome::kTransferred) r["seconds"] = row.seconds;
            results.push_back(std::move(r));
        }
        o["results"] = std::move(results);
        out << json::dump(o) << "\n";
        return;
    }
    out << "shard " << shard_text(summary.shard) << " of " << report.manifest_name << ": "
        << summary.rows.size() << " of " << summary.manifest_rows
        << " rows: " << summary.count(RowOutcome::kTransferred) << " transferred, "
        << summary.count(RowOutcome::kSkipped) << " skipped (done before), "
        << summary.count(RowOutcome::kFailed) << " failed";
    if (summary.stopped) out << ", " << summary.count(RowOutcome::kNotRun) << " not run";
    out << " in " << util::format_duration(summary.seconds) << " (" << summary.models_loaded
        << " models loaded)\n";
    for (const auto& row : summary.rows) {
        if (row.outcome != RowOutcome::kFailed) continue;
        out << "failed: " << report.manifest_name << ":" << row.line << " (row " << row.index
            << ", " << row.input << "): " << row.reason << "\n";
    }
}

int bulk_transfer_command(const std::vector<std::string>& args) {
    BulkTransferOptions options;
    BulkTransferConfig& config = options.config;
    std::string shard_text_arg;
    std::string from_style, to_style, motion_path, connect;
    bool json_output = false;
    Shard shard;
    cli::Command command(
        "coordinator transfer --store DIR --batch MANIFEST.csv --out DIR [--shard I/N] [options]",
        "Restyles every motion a CSV manifest lists (header: input,from,to[,method][,output]; "
        "relative inputs are relative to the manifest) with the store's models, resumably: each "
        "row's output DIR/<output> is written atomically with a done-marker DIR/<output>.done, "
        "and a rerun skips the rows that are done. Shard I of N (0-based) runs the rows whose "
        "index % N == I; without --shard, SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT say "
        "(else every row). A row's output is the single transfer's, byte for byte, with the same "
        "options. Exit 1 when a row failed (the others still run).");
    command
        .add_string("--store", "DIR", "model store (DIR/models/<style>/<version>/)", &config.store,
                    true)
        .add_string("--batch", "MANIFEST.csv", "the rows to transfer", &options.manifest_path, true)
        .add_string("--out", "DIR", "outputs and done-markers (created when missing)",
                    &config.out_dir, true)
        .add_string("--shard", "I/N",
                    "run shard I of N, 0-based (default: Slurm's array task, "
                    "else 0/1)",
                    &shard_text_arg)
        .add_string("--from", "STYLE", "(per row: the manifest's from column)", &from_style)
        .add_string("--to", "STYLE", "(per row: the manifest's to column)", &to_style)
        .add_string("--motion", "IN.bvh", "(per row: the manifest's input column)", &motion_path)
        .add_string("--connect", "tcp://HOST:PORT", "(not with --batch: bulk runs here)", &connect)
        .add_string("--method", "M",
                    "vanilla, projection or kmcg for rows without a method "
                    "(default " +
                        config.method + ")",
                    &config.method);
    add_transfer_flags(command, &config.options);
    command
        .add_int("--version", "V", "model version of both styles (default: latest)",
                 &config.version, int64_t{1})
        .add_int("--from-version", "V", "model version of every row's source style",
                 &config.from_version, int64_t{1})
        .add_int("--to-version", "V", "model version of every row's target style",
                 &config.to_version, int64_t{1})
        .add_int("--threads", "T", "LibTorch threads (default 1: run one shard per core)",
                 &config.threads, 1, 64)
        .add_int("--max-models", "M", "loaded models kept at once (default 8)", &config.max_models,
                 2, 1000)
        .add_flag("--json", "print the shard's summary as one JSON object", &json_output);
    return cli::run(
        "coordinator", command, args,
        [&]() -> Status {
            const std::pair<const char*, const char*> per_row[] = {
                {"--from", "from"}, {"--to", "to"}, {"--motion", "input"}};
            for (const auto& [given, column] : per_row) {
                if (command.given(given)) {
                    return Status::invalid_argument(std::string(given) +
                                                    " is per row with --batch: the manifest's '" +
                                                    column + "' column gives it");
                }
            }
            if (command.given("--connect")) {
                return Status::invalid_argument(
                    "--batch runs the transfers here with --store DIR; it does not take "
                    "--connect (run one shard per machine that holds a copy of the store)");
            }
            if (command.given("--shard")) {
                SB_ASSIGN_OR_RETURN(shard, parse_shard(shard_text_arg));
            } else {
                SB_ASSIGN_OR_RETURN(auto slurm, shard_from_slurm_environment());
                if (slurm) shard = *slurm;
            }
            config.shard = shard;
            return config.validate();
        },
        [&]() -> Status {
            util::install_stop_handlers();
            SB_ASSIGN_OR_RETURN(BulkTransferReport report, run_bulk_transfer(options));
            for (const auto& error : report.manifest_errors) {
                std::cerr << "coordinator: error: " << error << "\n";
            }
            if (report.manifest_errors.empty()) print(report, json_output);
            std::cout.flush();
            return report.verdict();
        });
}

}  // namespace sb::coord
