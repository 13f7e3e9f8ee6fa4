// render: draws motions to PNG. `strip` puts stick figures of one or more motions side by side
// (rows share frames, keyframes highlighted); `paths` overlays their root paths seen from above.
// Thin: the drawing is in sb_render (figure.h, canvas.h).
#include <charconv>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/log.h"
#include "examples/render/figure.h"

namespace {

struct Inputs {
    std::vector<std::string> motion_paths;  // BVH files, one row / path each
    std::vector<std::string> labels;        // one per motion; missing ones: the file name
    std::string out;                        // the PNG to write
    std::string title;                      // optional heading
    std::string keyframes;                  // "12,40,..." frames to mark
};

// "0,30,60" -> {0, 30, 60}.
sb::Result<std::vector<int>> parse_frame_list(const std::string& text, const std::string& flag) {
    std::vector<int> frames;
    size_t start = 0;
    while (start <= text.size() && !text.empty()) {
        size_t comma = text.find(',', start);
        if (comma == std::string::npos) comma = text.size();
        std::string item = text.substr(start, comma - start);
        int value = 0;
        auto [ptr, ec] = std::from_chars(item.data(), item.data() + item.size(), value);
        if (item.empty() || ec != std::errc() || ptr != item.data() + item.size() || value < 0) {
            return sb::Status::invalid_argument(flag + ": '" + item +
                                                "' is not a frame number (expected e.g. 0,30,60)");
        }
        frames.push_back(value);
        start = comma + 1;
    }
    return frames;
}

sb::Status check_inputs(const Inputs& in) {
    if (in.out.empty())
        return sb::Status::invalid_argument("missing required option --out FILE.png");
    if (in.motion_paths.empty()) {
        return sb::Status::invalid_argument(
            "missing required option --motion FILE.bvh (give one per "
            "row)");
    }
    if (in.labels.size() > in.motion_paths.size()) {
        return sb::Status::invalid_argument(std::to_string(in.labels.size()) + " labels for " +
                                            std::to_string(in.motion_paths.size()) +
                                            " motions: give at most one --label per --motion");
    }
    return {};
}

// Reads every motion and brings them to the first one's frame rate.
sb::Result<std::vector<sb::motion::Motion>> load_motions(const Inputs& in) {
    std::vector<sb::motion::Motion> motions;
    for (const std::string& path : in.motion_paths) {
        SB_ASSIGN_OR_RETURN(sb::motion::Motion m, sb::motion::read_bvh(path));
        if (!motions.empty() && std::abs(m.fps - motions.front().fps) > 1e-6) {
            SB_ASSIGN_OR_RETURN(m, sb::motion::resample(m, motions.front().fps));
        }
        motions.push_back(std::move(m));
    }
    return motions;
}

std::vector<sb::render::LabeledMotion> label(const Inputs& in,
                                             const std::vector<sb::motion::Motion>& motions) {
    std::vector<sb::render::LabeledMotion> out;
    for (size_t i = 0; i < motions.size(); ++i) {
        std::string name = i < in.labels.size()
                               ? in.labels[i]
                               : std::filesystem::path(in.motion_paths[i]).stem().string();
        out.push_back({name, &motions[i]});
    }
    return out;
}

void add_common(sb::cli::Command& command, Inputs* in) {
    command.add_string("--out", "FILE.png", "the picture to write", &in->out, /*required=*/true)
        .add_string_list("--motion", "FILE.bvh", "a motion to draw", &in->motion_paths)
        .add_string_list("--label", "TEXT", "label of the motion of the same position", &in->labels)
        .add_string("--keyframes", "LIST", "frames to mark as keyframes, e.g. 12,40,77",
                    &in->keyframes)
        .add_string("--title", "TEXT", "a heading above the picture", &in->title);
}

int strip_command(const std::vector<std::string>& args) {
    Inputs in;
    sb::render::StripOptions options;
    std::string frames;
    sb::cli::Command command(
        "render strip --out F.png --motion A.bvh [--motion B.bvh ...] [--label L ...] "
        "[--frames 0,30,60 | --count 8] [--keyframes 12,40]",
        "Stick figures of each motion (one row per motion) at the same frames, side view from\n"
        "the figure's right (it walks to the right), keyframes highlighted. Motions are brought\n"
        "to the first one's frame rate; frame numbers are at that rate. Without --frames, the\n"
        "keyframes are drawn if given, else --count evenly spaced frames.");
    add_common(command, &in);
    command.add_string("--frames", "LIST", "frames to draw, e.g. 0,30,60", &frames)
        .add_int("--count", "N", "evenly spaced poses per row (default 8)", &options.count, 1, 64)
        .add_double("--scale", "PX", "pixels per metre (default 110)", &options.pixels_per_metre,
                    20, 1000);
    return sb::cli::run(
        "render strip", command, args,
        [&]() -> sb::Status {
            SB_RETURN_IF_ERROR(check_inputs(in));
            if (!frames.empty()) {
                SB_ASSIGN_OR_RETURN(options.frames, parse_frame_list(frames, "--frames"));
            }
            if (!in.keyframes.empty()) {
                SB_ASSIGN_OR_RETURN(options.keyframes,
                                    parse_frame_list(in.keyframes, "--keyframes"));
            }
            options.title = in.title;
            return options.validate();
        },
        [&]() -> sb::Status {
            SB_ASSIGN_OR_RETURN(auto motions, load_motions(in));
            SB_ASSIGN_OR_RETURN(sb::render::Canvas canvas,
                                sb::render::render_strip(label(in, motions), options));
            SB_RETURN_IF_ERROR(sb::render::write_png(in.out, canvas));
            std::cout << in.out << " (" << canvas.width() << "x" << canvas.height() << ")\n";
            return {};
        });
}

int paths_command(const std::vector<std::string>& args) {
    Inputs in;
    sb::render::PathOptions options;
    sb::cli::Command command(
        "render paths --out F.png --motion A.bvh [--motion B.bvh ...] [--label L ...]",
        "Root paths of the motions seen from above (x right, z down), start dot, end arrow,\n"
        "keyframes ringed, 1 m grid.");
    add_common(command, &in);
    command.add_int("--size", "PX", "width and height of the plot (default 800)", &options.size,
                    200, 4000);
    return sb::cli::run(
        "render paths", command, args,
        [&]() -> sb::Status {
            SB_RETURN_IF_ERROR(check_inputs(in));
            if (!in.keyframes.empty()) {
                SB_ASSIGN_OR_RETURN(options.keyframes,
                                    parse_frame_list(in.keyframes, "--keyframes"));
            }
            options.title = in.title;
            return options.validate();
        },
        [&]() -> sb::Status {
            SB_ASSIGN_OR_RETURN(auto motions, load_motions(in));
            SB_ASSIGN_OR_RETURN(sb::render::Canvas canvas,
                                sb::render::render_paths(label(in, motions), options));
            SB_RETURN_IF_ERROR(sb::render::write_png(in.out, canvas));
            std::cout << in.out << " (" << canvas.width() << "x" << canvas.height() << ")\n";
            return {};
        });
}

}  // namespace

int main(int argc, char** argv) {
    sb::util::init_logging();
    std::vector<sb::cli::Subcommand> subcommands = {
        {"strip", "stick-figure strips of motions, one row each, frames side by side",
         strip_command},
        {"paths", "root paths of motions seen from above", paths_command},
    };
    return sb::cli::dispatch("render", "Draws motions (BVH) as PNG pictures.", argc, argv,
                             subcommands);
}
