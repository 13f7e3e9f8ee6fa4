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
//                "feature_dim": F or null, "condition_dim": C or null, "contact_joints": [...],
//                "published_joint_names": [...]: the names a bundle trained on these files
//                publishes, in skeleton order (joint_names.h; empty when no file was good)}}
// Exit status: 0 when every file is good, 1 when any failed, 2 on a usage error.
#include "site_trainer/inspect_command.h"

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

Status check_output_dir(const InspectOptions& config) {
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
Status reconstruct_file(const InspectOptions& config, const motion::PreparedFile& prepared,
                        FileRow& row) {
    const std::string name = row.report.path.string();
    auto decoded =
        motion::decode_motion(prepared.layout, prepared.encoded, prepared.resampled.skeleton);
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

}  // namespace

Status InspectReport::verdict() const {
    if (failed == 0) return {};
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

Result<InspectReport> run_inspect(const InspectOptions& config) {
    SB_RETURN_IF_ERROR(config.validate());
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
    InspectReport report;
    report.options = config;
    std::vector<FileRow>& rows = report.rows;
    auto visit = [&](const motion::FileReport& file, const motion::PreparedFile* prepared) {
        FileRow row;
        row.report = file;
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
    SB_ASSIGN_OR_RETURN(motion::Dataset dataset,
                        motion::scan_clips(config.data_dir, options, visit));

    for (const FileRow& r : rows) {
        if (!r.report.status.ok()) ++report.failed;
    }
    // The dataset's clips (with --mixed, files on another skeleton add none).
    report.clips = static_cast<int>(dataset.clips.size());
    report.good = static_cast<int>(rows.size()) - report.failed;
    if (report.good > 0) report.layout = std::move(dataset.layout);
    return report;
}

namespace {

json::Value report_json(const InspectReport& report) {
    const InspectOptions& config = report.options;
    json::Array files;
    for (const FileRow& r : report.rows) {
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
        f["unit"] =
            read ? json::Value(std::string(motion::length_unit_name(p.read.unit))) : json::Value();
        f["unit_detected"] = read && p.read.unit_detected;
        f["up"] = read ? json::Value(std::string(motion::up_axis_name(p.read.up))) : json::Value();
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
    const std::optional<motion::FeatureLayout>& layout = report.layout;
    json::Object summary;
    summary["files"] = static_cast<int64_t>(report.rows.size());
    summary["ok"] = report.good;
    summary["failed"] = report.failed;
    summary["clips"] = report.clips;
    summary["joints"] = layout ? json::Value(layout->joints()) : json::Value();
    summary["feature_dim"] = layout ? json::Value(layout->feature_dim()) : json::Value();
    summary["condition_dim"] = layout ? json::Value(layout->condition_dim()) : json::Value();
    json::Array contacts;
    if (layout) {
        for (const std::string& c : layout->contact_joints) contacts.emplace_back(c);
    }
    summary["contact_joints"] = std::move(contacts);
    json::Array names;
    if (layout) {
        for (const motion::Joint& joint : layout->skeleton.joints) names.emplace_back(joint.name);
    }
    summary["published_joint_names"] = std::move(names);
    json::Object out;
    out["data"] = config.data_dir;
    out["fps"] = config.fps;
    out["clip_frames"] = config.frames;
    out["stride"] = config.stride;
    out["reconstruct"] =
        config.reconstruct_dir.empty() ? json::Value() : json::Value(config.reconstruct_dir);
    out["files"] = std::move(files);
    out["summary"] = std::move(summary);
    return out;
}

// One row of the text table.
void print_row(const FileRow& r, size_t name_width, std::ostream& text) {
    const motion::FileReport& p = r.report;
    text << pad(p.path.filename().string(), name_width);
    bool read = p.frames_in > 0;  // parsed, even if it failed later (skeleton differs)
    text << pad(read ? std::to_string(p.frames_in) : "-", 8, true)
         << pad(read ? fixed(p.fps_in, p.fps_in == std::floor(p.fps_in) ? 0 : 3) : "-", 7, true)
         << pad(read ? std::to_string(p.joints) : "-", 6, true)
         << pad(read ? std::string(motion::length_unit_name(p.read.unit)) : "-", 5, true)
         << pad(read ? std::string(motion::up_axis_name(p.read.up)) : "-", 3, true)
         << pad(r.height_m ? fixed(*r.height_m, 2) + "m" : "-", 7, true);
    if (!p.status.ok()) {
        text << pad("-", 6, true) << "  error: " << p.status.message() << "\n";
        return;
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
             << general(r.error->root_mean_cm) << " cm, max " << general(r.error->root_max_cm)
             << " cm";
    }
    text << "\n";
}

}  // namespace

void print(const InspectReport& report, bool json, std::ostream& out) {
    if (json) {
        out << json::dump_pretty(report_json(report)) << "\n";
        out.flush();
        return;
    }
    const InspectOptions& config = report.options;
    std::ostringstream text;
    size_t name_width = 4;
    for (const FileRow& r : report.rows) {
        name_width = std::max(name_width, r.report.path.filename().string().size());
    }
    text << pad("FILE", name_width) << pad("FRAMES", 8, true) << pad("FPS", 7, true)
         << pad("JOINTS", 6, true) << pad("UNIT", 5, true) << pad("UP", 3, true)
         << pad("HEIGHT", 7, true) << pad("CLIPS", 6, true) << "  RESULT\n";
    for (const FileRow& r : report.rows) print_row(r, name_width, text);
    text << "summary: " << report.rows.size() << " files, " << report.good << " ok, "
         << report.failed << " failed; " << report.clips << " clips of " << config.frames
         << " frames at " << fixed(config.fps, 0) << " fps, stride " << config.stride;
    if (report.layout) {
        text << "; " << report.layout->joints() << " joints, F = " << report.layout->feature_dim()
             << ", C = " << report.layout->condition_dim() << ", contacts:";
        for (const std::string& c : report.layout->contact_joints) text << " " << c;
        // What a bundle trained on these files sends to the coordinator, which lists it to
        // every client: the site should read it.
        text << "\njoint names a bundle publishes (manifest layout):";
        const auto& joints = report.layout->skeleton.joints;
        for (size_t j = 0; j < joints.size(); ++j) text << (j == 0 ? " " : ", ") << joints[j].name;
    }
    text << "\n";
    if (!config.reconstruct_dir.empty()) {
        text << "reconstructions (BVH at " << fixed(config.fps, 0) << " fps) in "
             << config.reconstruct_dir << "\n";
    }
    out << text.str();
    out.flush();
}

int inspect_command(const std::vector<std::string>& args) {
    InspectOptions config;
    bool json = false;
    cli::Command command(
        "site_trainer inspect --data DIR [--json] [--reconstruct OUT_DIR] [--unit U] [--up A] "
        "[--mixed]",
        "Validates every .bvh file in DIR as training would read it: per file the frames, source "
        "fps, joints and clips it yields, or the exact error (file:line). Nothing is written "
        "unless --reconstruct is given. Exit status 1 if any file failed.");
    command
        .add_string("--data", "DIR", "directory of .bvh files", &config.data_dir, /*required=*/true)
        .add_flag("--json", "print a JSON report on stdout (fields in inspect_command.cpp)", &json)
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
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(InspectReport report, run_inspect(config));
            print(report, json);
            return report.verdict();
        });
}

}  // namespace sb::site
