// site_trainer inspect: validates every BVH file a site would train on and says, per file, what
// training would get from it (frames, source fps, joints, clips) or the exact error. With
// --reconstruct it also writes each motion decoded back from its features, so a user can see in
// Blender what the model will learn from, and prints how far that is from the original.
//
// --json prints one object on stdout:
//   {"data": DIR, "fps": 30, "clip_frames": 150, "stride": 8, "reconstruct": OUT_DIR or null,
//    "files": [{"file": NAME, "path": PATH, "ok": bool, "error": MESSAGE or null,
//               "frames": N, "fps": F, "joints": J, "frames_resampled": N30, "clips": K,
//               "unit": "cm" (m, cm, mm, in, cmu) or null, "unit_detected": bool,
//               "up": "Y" (Y, Z, -Y, -Z, X, -X) or null, "up_detected": bool,
//               "height_m": first frame's figure height (lowest to highest joint) or null,
//               "note": TEXT or null, "contact_fraction": {JOINT: share of frames on the
//               ground, ...} or null,
//               "reconstruction": null or {"output": PATH, "joint_error_mm_mean": x,
//                  "joint_error_mm_max": x, "root_error_cm_mean": x, "root_error_cm_max": x}}],
//    "summary": {"files": N, "ok": N, "failed": N, "clips": N, "joints": J or null,
//                "feature_dim": F or null, "condition_dim": C or null, "contact_joints": [...]}}
// Exit status: 0 when every file is good, 1 when any failed, 2 on a usage error.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <optional>
#include <sstream>

#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "site_trainer/commands.h"

namespace sb::site {

namespace {

struct InspectConfig {
    std::string data_dir;         // directory of .bvh files
    bool json = false;            // machine-readable output on stdout
    std::string reconstruct_dir;  // empty: nothing is written
    double fps = 30;              // resampling rate of the features, frames per second
    int frames = 150;             // frames per clip
    int stride = 8;               // frames between clip starts
    std::string unit = "auto";    // length unit of the files (motion::parse_length_unit)
    std::string up = "auto";      // up axis of the files (motion::parse_up_axis)
    bool mixed = false;           // files may have different skeletons (each on its own)

    Status validate() const {
        if (data_dir.empty()) return Status::invalid_argument("--data DIR is required");
        auto length_unit = motion::parse_length_unit(unit);
        if (!length_unit.ok()) return length_unit.status().with_prefix("--unit");
        auto up_axis = motion::parse_up_axis(up);
        if (!up_axis.ok()) return up_axis.status().with_prefix("--up");
        motion::ClipOptions options = clip_options();
        return options.validate();
    }
    // Call after validate().
    motion::ClipOptions clip_options() const {
        motion::ClipOptions options;
        options.fps = fps;
        options.frames = frames;
        options.stride = stride;
        if (auto u = motion::parse_length_unit(unit); u.ok()) options.bvh.unit = *u;
        if (auto a = motion::parse_up_axis(up); a.ok()) options.bvh.up = *a;
        options.mixed_skeletons = mixed;
        return options;
    }
};

struct FileRow {
    motion::FileReport report;
    std::optional<double> height_m;            // first frame: highest minus lowest joint, metres
    std::vector<std::string> contact_joints;   // the file's layout's contact joints
    std::vector<double> contact_fraction;      // per contact joint: frames flagged on the ground
    std::optional<motion::MotionError> error;  // written reconstruction vs the resampled original
    std::filesystem::path output;              // reconstruction written here
};

// Share of frames each contact joint is flagged on the ground: a quick check that the contact
// thresholds suit the data (a Z-up or a mis-scaled file shows 0% or 100%).
std::vector<double> contact_fractions(const motion::PreparedFile& prepared) {
    const motion::ChannelRange* range = prepared.layout.find_range("foot_contact");
    std::vector<double> out;
    if (range == nullptr || prepared.encoded.frames == 0) return out;
    size_t f = static_cast<size_t>(prepared.layout.feature_dim());
    for (int k = range->begin; k < range->end; ++k) {
        size_t on = 0;
        for (size_t t = 0; t < static_cast<size_t>(prepared.encoded.frames); ++t) {
            on += prepared.encoded.features[t * f + static_cast<size_t>(k)] > 0.5f;
        }
        out.push_back(static_cast<double>(on) / prepared.encoded.frames);
    }
    return out;
}

// How tall the figure stands in the first frame (Y up): a check of the unit and up axis a
// person can read at a glance (1.7 m, not 0.017 m or 0.3 m lying flat).
double first_frame_height(const motion::Motion& motion) {
    std::vector<motion::Vec3> p = motion::forward_kinematics_frame(motion, 0);
    double lo = p[0].y, hi = p[0].y;
    for (const motion::Vec3& v : p) {
        lo = std::min(lo, v.y);
        hi = std::max(hi, v.y);
    }
    return hi - lo;
}

std::string fixed(double v, int decimals) {
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, v);
    return buffer;
}

std::string general(double v) {
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), "%.2g", v);
    return buffer;
}

std::string pad(std::string s, size_t width, bool right = false) {
    if (s.size() >= width) return s + " ";
    std::string fill(width - s.size(), ' ');
    return (right ? fill + s : s + fill) + " ";
}

Status check_output_dir(const InspectConfig& config) {
    std::error_code ec;
    std::filesystem::path out = config.reconstruct_dir;
    SB_RETURN_IF_ERROR(util::ensure_directory(out));
    if (std::filesystem::equivalent(out, config.data_dir, ec)) {
        return Status::invalid_argument(
            "--reconstruct " + config.reconstruct_dir +
            " is the data directory: the reconstructions would overwrite the originals (choose "
            "another directory)");
    }
    return {};
}

// Decodes the file's features, writes the result as BVH and measures what the user will open
// (the written file, read back) against the resampled original.
Status reconstruct_file(const InspectConfig& config, const motion::PreparedFile& prepared,
                        FileRow& row) {
    const std::string name = row.report.path.string();
    auto decoded = motion::decode_motion(prepared.layout, prepared.encoded, prepared.resampled.skeleton);
    if (!decoded.ok()) return decoded.status().with_prefix(name);
    row.output = std::filesystem::path(config.reconstruct_dir) / row.report.path.filename();
    SB_RETURN_IF_ERROR(motion::write_bvh(row.output, *decoded));
    // Read back as the original was read: BVH does not say its unit or up axis, and a forced
    // one (--unit in, --up y) is not what the guesses would find.
    motion::BvhReadOptions read_back;
    read_back.unit = motion::length_unit_from_metres(prepared.source.skeleton.file_unit_in_metres);
    read_back.up = prepared.source.skeleton.file_up;
    auto written = motion::read_bvh(row.output, read_back);
    if (!written.ok()) return written.status().with_prefix("reading back the reconstruction");
    SB_ASSIGN_OR_RETURN(row.error, motion::measure_motion_error(prepared.resampled, *written));
    return {};
}

Status run_inspect(const InspectConfig& config) {
    motion::ClipOptions options = config.clip_options();
    bool reconstruct = !config.reconstruct_dir.empty();
    if (reconstruct) SB_RETURN_IF_ERROR(check_output_dir(config));

    int64_t total = 0;
    {
        std::error_code ec;
        for (std::filesystem::directory_iterator it(config.data_dir, ec), end; !ec && it != end;
             it.increment(ec)) {
            std::string ext = it->path().extension().string();
            for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
            if (ext == ".bvh") ++total;
        }
    }
    util::ProgressMeter progress("inspect", std::max<int64_t>(total, 1), "files");
    std::vector<FileRow> rows;
    auto visit = [&](const motion::FileReport& report, const motion::PreparedFile* prepared) {
        FileRow row;
        row.report = report;
        if (prepared != nullptr) {
            row.contact_joints = prepared->layout.contact_joints;
            row.contact_fraction = contact_fractions(*prepared);
            row.height_m = first_frame_height(prepared->source);
        }
        if (prepared != nullptr && reconstruct) {
            Status done = reconstruct_file(config, *prepared, row);
            if (!done.ok()) {
                row.report.status = done;
                row.output.clear();
            }
        }
        rows.push_back(std::move(row));
        progress.update(static_cast<int64_t>(rows.size()));
    };
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset, motion::scan_clips(config.data_dir, options, visit));

    int failed = 0;
    for (const FileRow& r : rows) {
        if (!r.report.status.ok()) ++failed;
    }
    // The dataset's clips (with --mixed, files on another skeleton add none).
    int clips = static_cast<int>(dataset.clips.size());
    int good = static_cast<int>(rows.size()) - failed;
    bool have_layout = good > 0;

    if (config.json) {
        json::Array files;
        for (const FileRow& r : rows) {
            json::Object f;
            const motion::FileReport& p = r.report;
            bool ok = p.status.ok();
            f["file"] = p.path.filename().string();
            f["path"] = p.path.string();
            f["ok"] = ok;
            f["error"] = ok ? json::Value() : json::Value(p.status.message());
            f["frames"] = p.frames_in;
            f["fps"] = p.fps_in;
            f["joints"] = p.joints;
            f["frames_resampled"] = p.frames_out;
            f["clips"] = ok ? p.clips : 0;
            bool read = p.frames_in > 0;
            f["unit"] = read ? json::Value(std::string(motion::length_unit_name(p.read.unit)))
                             : json::Value();
            f["unit_detected"] = read && p.read.unit_detected;
            f["up"] =
                read ? json::Value(std::string(motion::up_axis_name(p.read.up))) : json::Value();
            f["up_detected"] = read && p.read.up_detected;
            f["height_m"] = r.height_m ? json::Value(*r.height_m) : json::Value();
            f["note"] = p.note.empty() ? json::Value() : json::Value(p.note);
            json::Object contacts;
            for (size_t k = 0; k < r.contact_fraction.size() && k < r.contact_joints.size(); ++k) {
                contacts[r.contact_joints[k]] = r.contact_fraction[k];
            }
            f["contact_fraction"] = ok ? json::Value(std::move(contacts)) : json::Value();
            if (r.error && ok) {
                json::Object e;
                e["output"] = r.output.string();
                e["joint_error_mm_mean"] = r.error->joint_mean_mm;
                e["joint_error_mm_max"] = r.error->joint_max_mm;
                e["root_error_cm_mean"] = r.error->root_mean_cm;
                e["root_error_cm_max"] = r.error->root_max_cm;
                f["reconstruction"] = std::move(e);
            } else {
                f["reconstruction"] = json::Value();
            }
            files.emplace_back(std::move(f));
        }
        json::Object summary;
        summary["files"] = static_cast<int64_t>(rows.size());
        summary["ok"] = good;
        summary["failed"] = failed;
        summary["clips"] = clips;
        summary["joints"] = have_layout ? json::Value(dataset.layout.joints()) : json::Value();
        summary["feature_dim"] = have_layout ? json::Value(dataset.layout.feature_dim()) : json::Value();
        summary["condition_dim"] = have_layout ? json::Value(dataset.layout.condition_dim()) : json::Value();
        json::Array contacts;
        if (have_layout) {
            for (const std::string& c : dataset.layout.contact_joints) contacts.emplace_back(c);
        }
        summary["contact_joints"] = std::move(contacts);
        json::Object out;
        out["data"] = config.data_dir;
        out["fps"] = config.fps;
        out["clip_frames"] = config.frames;
        out["stride"] = config.stride;
        out["reconstruct"] = reconstruct ? json::Value(config.reconstruct_dir) : json::Value();
        out["files"] = std::move(files);
        out["summary"] = std::move(summary);
        std::cout << json::dump_pretty(out) << "\n";
    } else {
        std::ostringstream text;
        size_t name_width = 4;
        for (const FileRow& r : rows) name_width = std::max(name_width, r.report.path.filename().string().size());
        text << pad("FILE", name_width) << pad("FRAMES", 8, true) << pad("FPS", 7, true)
             << pad("JOINTS", 6, true) << pad("UNIT", 5, true) << pad("UP", 3, true)
             << pad("HEIGHT", 7, true) << pad("CLIPS", 6, true) << "  RESULT\n";
        for (const FileRow& r : rows) {
            const motion::FileReport& p = r.report;
            text << pad(p.path.filename().string(), name_width);
            bool read = p.frames_in > 0;  // parsed, even if it failed later (skeleton differs)
            text << pad(read ? std::to_string(p.frames_in) : "-", 8, true)
                 << pad(read ? fixed(p.fps_in, p.fps_in == std::floor(p.fps_in) ? 0 : 3) : "-", 7,
                        true)
                 << pad(read ? std::to_string(p.joints) : "-", 6, true)
                 << pad(read ? std::string(motion::length_unit_name(p.read.unit)) : "-", 5, true)
                 << pad(read ? std::string(motion::up_axis_name(p.read.up)) : "-", 3, true)
                 << pad(r.height_m ? fixed(*r.height_m, 2) + "m" : "-", 7, true);
            if (!p.status.ok()) {
                text << pad("-", 6, true) << "  error: " << p.status.message() << "\n";
                continue;
            }
            text << pad(std::to_string(p.clips), 6, true) << "  ok";
            if (!p.note.empty()) text << " (" << p.note << ")";
            if (!r.contact_fraction.empty()) {
                text << "; on ground";
                for (double c : r.contact_fraction) text << " " << fixed(100 * c, 0) << "%";
            }
            if (r.error) {
                text << "; reconstruction error: joints mean " << general(r.error->joint_mean_mm)
                     << " mm, max " << general(r.error->joint_max_mm) << " mm; root mean "
                     << general(r.error->root_mean_cm) << " cm, max "
                     << general(r.error->root_max_cm) << " cm";
            }
            text << "\n";
        }
        text << "summary: " << rows.size() << " files, " << good << " ok, " << failed << " failed; "
             << clips << " clips of " << config.frames << " frames at " << fixed(config.fps, 0)
             << " fps, stride " << config.stride;
        if (have_layout) {
            text << "; " << dataset.layout.joints() << " joints, F = " << dataset.layout.feature_dim()
                 << ", C = " << dataset.layout.condition_dim() << ", contacts:";
            for (const std::string& c : dataset.layout.contact_joints) text << " " << c;
        }
        text << "\n";
        if (reconstruct) {
            text << "reconstructions (BVH at " << fixed(config.fps, 0) << " fps) in "
                 << config.reconstruct_dir << "\n";
        }
        std::cout << text.str();
    }
    std::cout.flush();
    if (failed > 0) {
        std::string first;
        for (const FileRow& r : rows) {
            if (!r.report.status.ok()) {
                first = r.report.path.filename().string();
                break;
            }
        }
        return Status::invalid_argument(std::to_string(failed) + " of " + std::to_string(rows.size()) +
                                        " files failed (first: " + first +
                                        "); fix or remove them, the others were inspected");
    }
    return {};
}

}  // namespace

int inspect_command(const std::vector<std::string>& args) {
    InspectConfig config;
    cli::Command command(
        "site_trainer inspect --data DIR [--json] [--reconstruct OUT_DIR] [--unit U] [--up A] "
        "[--mixed]",
        "Validates every .bvh file in DIR as training would read it: per file the frames, source "
        "fps, joints and clips it yields, or the exact error (file:line). Nothing is written "
        "unless --reconstruct is given. Exit status 1 if any file failed.");
    command
        .add_string("--data", "DIR", "directory of .bvh files", &config.data_dir, /*required=*/true)
        .add_flag("--json", "print a JSON report on stdout (fields in inspect_command.cpp)",
                  &config.json)
        .add_string(
            "--reconstruct", "OUT_DIR",
            "write each motion decoded back from its features (BVH at --fps) to OUT_DIR and "
            "print the reconstruction error",
            &config.reconstruct_dir)
        .add_double("--fps", "F", "frame rate of the features (default 30)", &config.fps, 1, 2000)
        .add_int("--frames", "N", "frames per clip (default 150)", &config.frames, 1, 100000)
        .add_int("--stride", "N", "frames between clip starts (default 8)", &config.stride, 1,
                 100000)
        .add_string("--unit", "UNIT",
                    "length unit of the files: auto (from the figure's size), m, cm, mm, in, cmu "
                    "(default auto; inch files need 'in')",
                    &config.unit)
        .add_string("--up", "AXIS",
                    "up axis of the files: auto (feet to head), y, z, -y, -z, x, -x (default auto)",
                    &config.up)
        .add_flag("--mixed",
                  "files may have different skeletons: each is read, encoded and reconstructed on "
                  "its own (training needs one skeleton; clips count only for the first file's)",
                  &config.mixed);
    return cli::run(
        "site_trainer", command, args, [&] { return config.validate(); },
        [&] { return run_inspect(config); });
}

}  // namespace sb::site
