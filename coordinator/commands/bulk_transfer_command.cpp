#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <iostream>
#include <string>
#include <utility>

#include "common/util/cli.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "common/util/signals.h"
#include "coordinator/commands/bulk_transfer.h"
#include "coordinator/commands/transfer_flags.h"

// `coordinator transfer --batch`: the shard from --shard or Slurm's environment, the flags, the
// report's verdict and its text or JSON (running a shard is bulk_transfer.cpp).
namespace sb::coord {
namespace {

constexpr int64_t kMaxShards = 1000000;

Result<int64_t> parse_int(std::string_view text, std::string_view what) {
    int64_t value = 0;
    const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (text.empty() || ec != std::errc() || ptr != text.data() + text.size()) {
        return Status::invalid_argument(std::string(what) + ": expected an integer, got '" +
                                        std::string(text) + "'");
    }
    return value;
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

bool is_bulk_transfer(const std::vector<std::string>& args) {
    for (const auto& arg : args) {
        if (arg == "--batch" || arg.starts_with("--batch=")) return true;
    }
    return false;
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

int bulk_transfer_command(const std::vector<std::string>& args,
                          std::function<void(int64_t rows_run)> after_row) {
    BulkTransferOptions options;
    BulkTransferConfig& config = options.config;
    config.after_row = std::move(after_row);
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
