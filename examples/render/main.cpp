// render: draws motions to PNG. `strip` puts stick figures of one or more motions side by side
// (rows share frames, keyframes highlighted); `paths` overlays their root paths seen from above.
// `html` writes a page that plays motions in a browser (three.js); `audit` writes the auditor's
// page of a coordinator store. Thin: the drawing is in sb_render (figure.h, canvas.h), the pages
// in sb_viewer (examples/viewer).
#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/log.h"
#include "examples/render/figure.h"
#include "examples/viewer/audit_page.h"
#include "examples/viewer/motion_page.h"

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

// The transfer JSON whose output is `path` (the same file), or nullptr.
const sb::viewer::TransferKeyframes* transfer_of(
    const std::vector<sb::viewer::TransferKeyframes>& transfers, const std::string& path) {
    for (const auto& t : transfers) {
        std::error_code error;
        if (std::filesystem::equivalent(t.output, path, error)) return &t;
    }
    return nullptr;
}

int html_command(const std::vector<std::string>& args) {
    Inputs in;
    std::vector<std::string> transfer_paths;
    sb::viewer::MotionPageOptions options;
    sb::cli::Command command(
        "render html --out F.html --motion A.bvh [--motion B.bvh ...] [--label L ...] "
        "[--transfer T.json ...] [--title TEXT]",
        "A web page that plays the motions in lock-step in a browser (three.js, embedded: the\n"
        "page fetches nothing, open it from disk): side by side or overlaid, play, speed, a\n"
        "frame slider, the camera following the root, and per motion a timeline of its mean\n"
        "joint acceleration, foot contacts and the keyframes a transfer pinned. Motions are\n"
        "brought to the first one's frame rate. --transfer takes the JSON that `coordinator\n"
        "transfer --json` printed; its keyframe_frames are marked on the motion it wrote.");
    command.add_string("--out", "FILE.html", "the page to write", &in.out, /*required=*/true)
        .add_string_list("--motion", "FILE.bvh", "a motion to play", &in.motion_paths)
        .add_string_list("--label", "TEXT", "label of the motion of the same position", &in.labels)
        .add_string_list("--transfer", "FILE.json",
                         "`coordinator transfer --json` output of one of the motions",
                         &transfer_paths)
        .add_string("--title", "TEXT", "the page's heading", &options.title);
    return sb::cli::run(
        "render html", command, args, [&]() -> sb::Status { return check_inputs(in); },
        [&]() -> sb::Status {
            std::vector<sb::viewer::TransferKeyframes> transfers;
            for (const std::string& path : transfer_paths) {
                SB_ASSIGN_OR_RETURN(auto t, sb::viewer::read_transfer_keyframes(path));
                transfers.push_back(std::move(t));
            }
            std::vector<sb::viewer::PageMotion> motions;
            for (size_t i = 0; i < in.motion_paths.size(); ++i) {
                const std::string& path = in.motion_paths[i];
                sb::viewer::PageMotion pm;
                SB_ASSIGN_OR_RETURN(pm.motion, sb::motion::read_bvh(path));
                pm.file = path;
                pm.label = i < in.labels.size() ? in.labels[i]
                                                : std::filesystem::path(path).stem().string();
                pm.source_fps = pm.motion.fps;
                pm.source_frames = pm.motion.frames();
                if (!motions.empty() &&
                    std::abs(pm.motion.fps - motions.front().motion.fps) > 1e-6) {
                    SB_ASSIGN_OR_RETURN(
                        pm.motion, sb::motion::resample(pm.motion, motions.front().motion.fps));
                }
                if (const auto* t = transfer_of(transfers, path)) {
                    pm.keyframes = sb::viewer::rescale_frames(t->frames, t->fps, pm.motion.fps,
                                                              pm.motion.frames());
                    pm.keyframes_from = transfer_paths[static_cast<size_t>(t - transfers.data())];
                }
                motions.push_back(std::move(pm));
            }
            for (size_t i = 0; i < transfers.size(); ++i) {
                const bool shown = std::any_of(motions.begin(), motions.end(), [&](const auto& m) {
                    return m.keyframes_from == transfer_paths[i];
                });
                if (!shown) {
                    return sb::Status::invalid_argument(transfer_paths[i] + ": its output '" +
                                                        transfers[i].output +
                                                        "' is none of the --motion files (give the "
                                                        "transfer's output as a --motion)");
                }
            }
            const auto& first = motions.front().motion;
            options.subtitle = std::to_string(motions.size()) + " motion(s) at " +
                               sb::json::dump(sb::json::Value(first.fps)) +
                               " fps. Drag to turn the view, scroll to zoom, space to play.";
            SB_ASSIGN_OR_RETURN(std::string page, sb::viewer::motion_page_html(motions, options));
            SB_RETURN_IF_ERROR(sb::util::write_file_atomic(in.out, page));
            std::cout << in.out << " (" << motions.size() << " motions, " << page.size()
                      << " bytes)\n";
            return {};
        });
}

int audit_command(const std::vector<std::string>& args) {
    std::string store;
    std::string out;
    std::string title = "StyleBridge: audit";
    std::vector<std::string> receipts;
    sb::cli::Command command(
        "render audit --store DIR --out F.html [--receipt FILE ...] [--title TEXT]",
        "The auditor's page of a coordinator store (a web page, open it from disk): the hash\n"
        "chain's verification and head hash, the sites and their bundles (DP epsilon, audit\n"
        "verdict, base), the transfers per client, the refusals, and every other record of\n"
        "`coordinator audit report --json`, which it is made from. --receipt checks a receipt\n"
        "a peer kept (`coordinator transfer --receipt`, `site_trainer publish --json`, "
        "`coordinator\n"
        "audit head`) against the log and shows the verdict beside its record. A broken chain\n"
        "is shown on the page (exit 0), as `coordinator audit report` does.");
    command.add_string("--store", "DIR", "coordinator store", &store, /*required=*/true)
        .add_string("--out", "FILE.html", "the page to write", &out, /*required=*/true)
        .add_string_list("--receipt", "FILE", "a receipt to check against the log", &receipts)
        .add_string("--title", "TEXT", "the page's heading", &title);
    return sb::cli::run("render audit", command, args, nullptr, [&]() -> sb::Status {
        SB_ASSIGN_OR_RETURN(sb::viewer::AuditPageData audit,
                            sb::viewer::read_audit(store, receipts));
        SB_ASSIGN_OR_RETURN(std::string page, sb::viewer::audit_page_html(audit, title));
        SB_RETURN_IF_ERROR(sb::util::write_file_atomic(out, page));
        std::cout << out << " (" << audit.records << " records, chain "
                  << (audit.chain_ok ? "verified, head " + audit.head_hash
                                     : "BROKEN at line " + std::to_string(audit.bad_line))
                  << ")\n";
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
        {"html", "a web page playing motions in lock-step (three.js)", html_command},
        {"audit", "the auditor's web page of a coordinator store", audit_command},
    };
    return sb::cli::dispatch("render", "Draws motions (BVH) as PNG pictures and web pages.", argc,
                             argv, subcommands);
}
