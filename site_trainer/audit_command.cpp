// site_trainer audit: the memorization audit of a model before it is published (audit.h); the
// command parses, runs the library and prints.
#include "site_trainer/audit_command.h"

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <charconv>
#include <sstream>

#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/audit.h"
#include "site_trainer/commands.h"

namespace sb::site {

namespace {

Result<std::vector<int64_t>> parse_times(const std::string& text) {
    std::vector<int64_t> times;
    std::stringstream in(text);
    std::string item;
    while (std::getline(in, item, ',')) {
        int64_t t = 0;
        auto [ptr, ec] = std::from_chars(item.data(), item.data() + item.size(), t);
        if (item.empty() || ec != std::errc() || ptr != item.data() + item.size()) {
            return Status::invalid_argument(
                "--loss-times: expected integers separated by commas, "
                "got '" +
                text + "'");
        }
        times.push_back(t);
    }
    return times;
}

}  // namespace

Result<AuditReport> run_audit(const AuditCommandOptions& options) {
    at::set_num_threads(options.threads);
    SB_ASSIGN_OR_RETURN(AuditReport report, run_audit(options.audit, [](const std::string& line) {
                            spdlog::info("{}", line);
                        }));
    if (!options.summary_path.empty()) {
        SB_RETURN_IF_ERROR(util::write_file_atomic(options.summary_path,
                                                   json::dump_pretty(model::to_json(report.record)))
                               .with_prefix("--out " + options.summary_path));
    }
    return report;
}

void print(const AuditReport& report, bool json, std::ostream& out) {
    out << (json ? json::dump_pretty(to_json(report)) : format_audit_report(report));
}

Status audit_verdict(const AuditReport& report) {
    if (report.record.verdict == "pass") return {};
    std::string reasons;
    for (const auto& f : report.failures) reasons += (reasons.empty() ? "" : "; ") + f;
    return Status::cancelled("audit of " + report.options.model_dir.string() +
                             " failed: " + reasons +
                             " (retrain with DP-SGD, --dp-epsilon, or with fewer steps; do not "
                             "publish this model)");
}

int audit_command(const std::vector<std::string>& args) {
    AuditCommandOptions command_options;
    AuditOptions& options = command_options.audit;
    std::string model_dir, data_dir, holdout_dir, base_dir, loss_times = "20,100,250";
    bool json = false;
    const AuditOptions defaults;
    cli::Command command(
        "site_trainer audit --model MODEL_DIR --data TRAIN_DIR --holdout HELD_DIR [options]",
        "Checks a model for memorization before it is published. Copies: samples from the model on "
        "paths of training clips, each one's distance to the nearest training and held-out clip "
        "(root-aligned body frame, worst temporal window and body part) and the nearest-neighbour "
        "ratio test of Carlini et al. 2023, calibrated on the held-out clips. Membership: the "
        "denoising loss of training against held-out clips (ROC AUC, TPR at a low FPR, bootstrap "
        "intervals over files). Prints a verdict against the thresholds; exit 1 when it fails. "
        "--out writes the summary that `publish --audit` attaches to the signed bundle. HELD_DIR: "
        "recordings of the same style the model was not trained on (by file).");
    command.add_string("--model", "MODEL_DIR", "model directory written by train", &model_dir, true)
        .add_string("--data", "TRAIN_DIR", "the .bvh files the model was trained on", &data_dir,
                    true)
        .add_string("--holdout", "HELD_DIR", "held-out .bvh files of the same style", &holdout_dir,
                    true)
        .add_string("--base", "BASE_DIR",
                    "an adapter's base model (default: the one its base.json names)", &base_dir)
        .add_int("--stride", "N", "frames between clip starts, as train's --stride (default 8)",
                 &options.stride, 1, 10000)
        .add_int("--samples", "N", "generated motions (default 64)", &options.samples, 2, 100000)
        .add_int("--ddim-steps", "S", "DDIM steps per sample (default 50)", &options.ddim_steps, 1,
                 1000)
        .add_int("--window", "FRAMES", "frames per distance window (default 30)",
                 &options.window_frames, 2, 100000)
        .add_int("--neighbours", "K", "training clips the ratio's mean is over (default 50)",
                 &options.neighbours, 2, 10000)
        .add_double("--nn-quantile", "Q",
                    "share of held-out clips the ratio threshold flags (default 0.01)",
                    &options.nn_quantile, 0.0, 1.0)
        .add_string("--loss-times", "T,...",
                    "diffusion times of the loss test (default 20,100,250)", &loss_times)
        .add_int("--noise-draws", "K", "noises per clip and time (default 4)", &options.noise_draws,
                 1, 256)
        .add_double("--fpr", "P", "false-positive rate the TPR is read at (default 0.01)",
                    &options.fpr, 0.0, 1.0)
        .add_int("--bootstrap", "N", "bootstrap resamples (default 1000)", &options.bootstrap, 10,
                 100000)
        .add_double("--max-auc", "A", "verdict: largest membership AUC that passes (default 0.6)",
                    &options.max_auc, 0.0, 1.0)
        .add_double("--max-tpr", "P", "verdict: largest TPR at --fpr that passes (default 0.1)",
                    &options.max_tpr, 0.0, 1.0)
        .add_double("--max-flagged", "P",
                    "verdict: largest share of samples the ratio test may flag (default 0.05)",
                    &options.max_flagged_share, 0.0, 1.0)
        .add_int("--seed", "S", "seed of the samples, noises and bootstrap (default 0)",
                 &options.seed, uint64_t{0}, uint64_t{1} << 53)
        .add_int("--batch", "B", "clips per model call (default 32)", &options.batch, 1, 4096)
        .add_int("--threads", "T", "LibTorch threads (default 1)", &command_options.threads, 1, 64)
        .add_string("--out", "FILE", "write the audit summary (publish --audit FILE attaches it)",
                    &command_options.summary_path)
        .add_flag("--json", "print the report as JSON", &json);
    return cli::run(
        "site_trainer", command, args,
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(options.loss_times, parse_times(loss_times));
            options.model_dir = model_dir;
            options.training_dir = data_dir;
            options.holdout_dir = holdout_dir;
            options.base_dir = base_dir;
            return options.validate();
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(AuditReport report, run_audit(command_options));
            print(report, json);
            std::cout.flush();
            return audit_verdict(report);
        });
}

}  // namespace sb::site
