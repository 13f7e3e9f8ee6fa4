// evaluate: the paper's evaluation (Tables 1 and 2) of every style pair of a model store on
// held-out motions. See evaluation.h for the protocol; it is printed with every run.
//
//   evaluate --data ROOT --store DIR [--styles a,b,...] [--methods vanilla,kmcg]
//            [--sources N] [--references M] [--batch B] [--steps S] [--keyframes K]
//            [--alpha A] [--blend B] [--keyframe-restyle W] [--content C]
//            [--seed S] [--fpd-poses P] [--no-cycle] [--generated] [--restyled]
//            [--steps-sweep S,...]
//            [--threads T]
//            [--json | --json-out FILE]
#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <cstdlib>
#include <iostream>
#include <sstream>

#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/heap.h"
#include "common/util/json.h"
#include "common/util/log.h"
#include "coordinator/commands/transfer_flags.h"
#include "examples/evaluate/evaluation.h"

namespace {

std::vector<std::string> split_commas(const std::string& text) {
    std::vector<std::string> out;
    std::stringstream in(text);
    std::string item;
    while (std::getline(in, item, ',')) {
        if (!item.empty()) out.push_back(item);
    }
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    sb::util::configure_heap_for_tensors();  // tensors reuse freed memory (heap.h)
    sb::util::init_logging();
    sb::eval::EvaluationOptions options;
    std::string data_root, store, styles, methods = "vanilla,kmcg", json_out, steps_sweep,
                                          audit_root;
    int threads = 1;
    bool no_cycle = false;
    bool json = false;
    sb::cli::Command command(
        "evaluate --data ROOT --store DIR [options]",
        "Runs every ordered style pair of a model store on held-out motions (ROOT/<style>/*.bvh, "
        "not the training clips) with each method and prints the paper's Table 1 (cycle "
        "consistency) and Table 2 (FPD, FMD), FMD to the target and to the source style per "
        "pair, and the protocol.");
    command
        .add_string("--data", "ROOT", "held-out motions, one directory per style", &data_root, true)
        .add_string("--store", "DIR", "model store (DIR/models/<style>/<version>/)", &store, true)
        .add_string("--styles", "A,B,...", "styles to evaluate (default: all with data and model)",
                    &styles)
        .add_string("--methods", "M,...", "of vanilla, projection, kmcg (default vanilla,kmcg)",
                    &methods)
        .add_int("--sources", "N", "transfer inputs per style (default 32)", &options.sources, 2)
        .add_int("--references", "M", "real reference clips per style (default 64)",
                 &options.references, 2)
        .add_int("--batch", "B", "clips per sampler batch (default 32)", &options.batch, 1);
    sb::coord::add_transfer_flags(command, &options.transfer, {.min_gap = true, .noise = true});
    command
        .add_double("--fpd-poses", "P", "salient poses per 150 frames for FPD (default 5)",
                    &options.fpd_poses, 0.01, 150.0)
        .add_flag("--no-cycle", "skip the cycle-consistency transfers (Table 1)", &no_cycle)
        .add_flag("--generated",
                  "add a 'generated' row: the target model sampled from noise on each source's "
                  "path (no inversion, no keyframes), what the path alone gives",
                  &options.generated)
        .add_flag("--own",
                  "add each style's own samples: its model sampled from noise on its sources' "
                  "paths, scored against its references (FMD, posture, acceleration)",
                  &options.own)
        .add_string("--audit-root", "DIR",
                    "also run each style's memorization audit against DIR/<style>/train (its "
                    "training files) and DIR/<style>/held (files it was not trained on)",
                    &audit_root)
        .add_flag("--restyled",
                  "add a 'restyled' row: every source frame restyled as KMCG's measurement is "
                  "(--keyframe-restyle), no diffusion",
                  &options.restyled)
        .add_string("--steps-sweep", "S,...",
                    "also rerun every pair at these DDIM step counts (e.g. 10,20,50,100) and "
                    "print FMD to the target and joint acceleration per count",
                    &steps_sweep)
        .add_int("--threads", "T", "LibTorch threads (default 1)", &threads, 1, 64)
        .add_flag("--json", "print the numbers as one JSON object instead of tables", &json)
        .add_string("--json-out", "FILE",
                    "also write the numbers as JSON to FILE (tables on stdout)", &json_out);
    std::vector<std::string> args(argv + 1, argv + argc);
    return sb::cli::run(
        "evaluate", command, args,
        [&]() -> sb::Status {
            options.data_root = data_root;
            options.store = store;
            options.audit_root = audit_root;
            options.styles = split_commas(styles);
            options.methods.clear();
            for (const std::string& name : split_commas(methods)) {
                SB_ASSIGN_OR_RETURN(auto method, sb::diffusion::parse_transfer_method(name));
                options.methods.push_back(method);
            }
            options.cycle = !no_cycle;
            for (const std::string& item : split_commas(steps_sweep)) {
                char* end = nullptr;
                const long steps = std::strtol(item.c_str(), &end, 10);
                if (end == item.c_str() || *end != '\0') {
                    return sb::Status::invalid_argument("--steps-sweep: '" + item +
                                                        "' is not a whole number of steps "
                                                        "(give a list like 10,20,50,100)");
                }
                options.steps_sweep.push_back(static_cast<int>(steps));
            }
            if (json && !json_out.empty()) {
                return sb::Status::invalid_argument(
                    "--json prints the JSON on stdout, --json-out writes it to a file: pass one");
            }
            return options.validate();
        },
        [&]() -> sb::Status {
            at::set_num_threads(threads);
            SB_ASSIGN_OR_RETURN(auto result,
                                sb::eval::evaluate(options, [](const std::string& line) {
                                    spdlog::info("{}", line);
                                }));
            const std::string numbers = sb::json::dump_pretty(sb::eval::to_json(result)) + "\n";
            if (json) {
                std::cout << numbers;
                return {};
            }
            std::cout << sb::eval::format_report(result);
            if (!json_out.empty()) {
                SB_RETURN_IF_ERROR(sb::util::write_file_atomic(json_out, numbers));
            }
            return {};
        });
}
