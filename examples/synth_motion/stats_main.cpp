// synth_stats: prints the style statistics (style_stats.h) of BVH files, per file and per
// style (the file-name prefix before the last '_'), so a sampled or transferred motion can be
// compared with the synthetic styles by number.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/json.h"
#include "common/util/log.h"
#include "examples/synth_motion/style_stats.h"

namespace {

struct Config {
    std::string data;   // a .bvh file or a directory of them
    bool json = false;  // machine-readable output
};

std::string group_of(const std::filesystem::path& file) {
    std::string stem = file.stem().string();
    size_t underscore = stem.rfind('_');
    return underscore == std::string::npos || underscore == 0 ? stem : stem.substr(0, underscore);
}

sb::Status print_stats(const Config& config) {
    namespace fs = std::filesystem;
    std::vector<fs::path> files;
    std::error_code ec;
    if (fs::is_directory(config.data, ec)) {
        for (const auto& entry : fs::directory_iterator(config.data, ec)) {
            if (entry.path().extension() == ".bvh") files.push_back(entry.path());
        }
        std::sort(files.begin(), files.end());
        if (files.empty()) {
            return sb::Status::not_found(config.data + ": no .bvh files in this directory");
        }
    } else if (fs::exists(config.data, ec)) {
        files.push_back(config.data);
    } else {
        return sb::Status::not_found(config.data + ": no such file or directory");
    }
    std::map<std::string, std::vector<sb::synth::StyleStats>> groups;
    sb::json::Object per_file;
    std::string table = sb::synth::stats_table_header();
    for (const fs::path& file : files) {
        SB_ASSIGN_OR_RETURN(sb::motion::Motion motion, sb::motion::read_bvh(file));
        auto stats = sb::synth::compute_style_stats(motion);
        if (!stats.ok()) return stats.status().with_prefix(file.string());
        groups[group_of(file)].push_back(*stats);
        per_file[file.filename().string()] = stats->to_json();
        table += sb::synth::stats_table_row(file.filename().string(), *stats);
    }
    sb::json::Object per_group;
    if (files.size() > 1) table += "\n";
    for (const auto& [name, list] : groups) {
        sb::synth::StyleStats m = sb::synth::mean_stats(list);
        per_group[name] = m.to_json();
        if (files.size() > 1) {
            table += sb::synth::stats_table_row(name + " (" + std::to_string(list.size()) + ")", m);
        }
    }
    if (config.json) {
        sb::json::Object out;
        out["files"] = per_file;
        out["groups"] = per_group;
        std::cout << sb::json::dump_pretty(out) << "\n";
    } else {
        std::cout << table;
    }
    return {};
}

}  // namespace

int main(int argc, char** argv) {
    sb::util::init_logging();
    Config config;
    sb::cli::Command command(
        "synth_stats --data FILE_OR_DIR [--json]",
        "Style statistics of BVH motions (speed, cadence, knee and elbow flexion, arm swing,\n"
        "pelvis bounce, trunk lean, head height, foot lift, foot sliding), per file and averaged\n"
        "per style (file names <style>_<index>.bvh).");
    command.add_string("--data", "PATH", "a .bvh file or a directory of them", &config.data, true)
        .add_flag("--json", "print JSON instead of a table", &config.json);
    std::vector<std::string> args(argv + 1, argv + argc);
    return sb::cli::run("synth_stats", command, args, nullptr, [&] { return print_stats(config); });
}
