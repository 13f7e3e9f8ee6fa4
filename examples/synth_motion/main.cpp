// synth_motion: writes BVH files of a synthetic humanoid walking in a named style, the embedded
// default data of the quickstart and the tests. Thin: the gait model is in sb_synth (gait.h).
#include <spdlog/spdlog.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/log.h"
#include "examples/synth_motion/gait.h"
#include "examples/synth_motion/styles.h"

namespace {

struct Config {
    std::string out;      // directory the BVH files go to (created if missing)
    std::string style;    // a style name, or "list"
    int clips = 1;        // number of files
    uint64_t seed = 1;    // fixes paths and style draws
    double fps = 30;      // frames per second of the files
    int frames = 0;       // frames per file; 0 draws 10-15 s per file
    int first_index = 0;  // index of the first clip (file names and random streams)
};

sb::Status generate(const Config& config) {
    SB_RETURN_IF_ERROR(sb::util::ensure_directory(config.out));
    auto started = std::chrono::steady_clock::now();
    long total_frames = 0;
    for (int i = 0; i < config.clips; ++i) {
        sb::synth::WalkOptions options;
        options.style = config.style;
        options.seed = config.seed;
        options.clip_index = config.first_index + i;
        options.fps = config.fps;
        options.frames = config.frames;
        SB_ASSIGN_OR_RETURN(sb::synth::Walk walk, sb::synth::generate_walk(options));
        std::filesystem::path path = std::filesystem::path(config.out) /
                                     sb::synth::clip_file_name(config.style, options.clip_index);
        sb::Status written = sb::motion::write_bvh(path, walk.motion, sb::util::FileAccess::kUmask);
        if (!written.ok()) return written.with_prefix(path.string());
        total_frames += walk.motion.frames();
        spdlog::debug("wrote {} ({} frames)", path.string(), walk.motion.frames());
    }
    double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    spdlog::info("wrote {} {} clips ({} frames at {} fps) to {} in {:.3f} s", config.clips,
                 config.style, total_frames, config.fps, config.out, seconds);
    return {};
}

}  // namespace

int main(int argc, char** argv) {
    sb::util::init_logging();
    Config config;
    sb::cli::Command command(
        "synth_motion --out DIR --style NAME --clips N --seed S [--fps F] [--frames T]",
        "Writes N BVH files (<style>_<index>.bvh, centimetres, Y up) of a synthetic humanoid\n"
        "walking along varied paths in a named style. The same seed gives the same bytes; the\n"
        "path depends only on the seed and the clip index, so styles made with one seed walk\n"
        "comparable routes. '--style list' prints the styles.\n\nstyles:\n" +
            sb::synth::describe_styles());
    command
        .add_string("--out", "DIR", "directory for the BVH files (created if missing)", &config.out)
        .add_string("--style", "NAME", "walking style, or 'list'", &config.style, /*required=*/true)
        .add_int("--clips", "N", "number of files (default 1)", &config.clips, 1, 100000)
        .add_int("--seed", "S", "random seed (default 1)", &config.seed)
        .add_double("--fps", "F", "frames per second (default 30)", &config.fps, 1, 1000)
        .add_int("--frames", "T", "frames per file (default: 10-15 s each)", &config.frames, 2,
                 1000000)
        .add_int("--first-index", "I", "index of the first clip (default 0)", &config.first_index,
                 0, 1000000);
    std::vector<std::string> args(argv + 1, argv + argc);
    bool listing = false;
    return sb::cli::run(
        "synth_motion", command, args,
        [&]() -> sb::Status {
            if (config.style == "list") {
                listing = true;
                return {};
            }
            if (!sb::synth::is_style(config.style)) {
                return sb::synth::style_means(config.style).status().with_prefix("--style");
            }
            if (config.out.empty()) {
                return sb::Status::invalid_argument("missing required option --out DIR");
            }
            return {};
        },
        [&]() -> sb::Status {
            if (listing) {
                std::cout << sb::synth::describe_styles();
                return {};
            }
            return generate(config);
        });
}
