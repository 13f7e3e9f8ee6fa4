#include "examples/viewer/motion_page.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "common/metrics/motion_metrics.h"
#include "common/motion/features.h"
#include "common/motion/mirror.h"
#include "common/util/fs.h"
#include "examples/viewer/html.h"
#include "examples/viewer/page_assets.h"

namespace sb::viewer {

namespace {

void append_le(std::vector<unsigned char>& out, float value) {
    uint32_t bits = 0;
    std::memcpy(&bits, &value, sizeof bits);
    for (int b = 0; b < 4; ++b) out.push_back(static_cast<unsigned char>((bits >> (8 * b)) & 0xff));
}

void append_le(std::vector<unsigned char>& out, int16_t value) {
    const auto bits = static_cast<uint16_t>(value);
    out.push_back(static_cast<unsigned char>(bits & 0xff));
    out.push_back(static_cast<unsigned char>(bits >> 8));
}

double rounded(double value, double step) { return std::round(value / step) * step; }

// "root", "body" and "body_scale" of the page data (see motion_page.h).
void add_positions(const motion::Motion& m, json::Object& out) {
    const std::vector<motion::Vec3> world = motion::forward_kinematics(m);
    const size_t frames = static_cast<size_t>(m.frames());
    const size_t joints = static_cast<size_t>(m.joints());
    double largest = 0;
    for (size_t t = 0; t < frames; ++t) {
        const motion::Vec3& root = world[t * joints];
        for (size_t j = 1; j < joints; ++j) {
            const motion::Vec3 d = world[t * joints + j] - root;
            largest = std::max({largest, std::abs(d.x), std::abs(d.y), std::abs(d.z)});
        }
    }
    const double scale = largest > 0 ? largest / 32767.0 : 1e-4;
    std::vector<unsigned char> root_bytes;
    std::vector<unsigned char> body_bytes;
    root_bytes.reserve(frames * 12);
    body_bytes.reserve(frames * (joints - 1) * 6);
    for (size_t t = 0; t < frames; ++t) {
        const motion::Vec3& root = world[t * joints];
        for (double v : {root.x, root.y, root.z}) append_le(root_bytes, static_cast<float>(v));
        for (size_t j = 1; j < joints; ++j) {
            const motion::Vec3 d = world[t * joints + j] - root;
            for (double v : {d.x, d.y, d.z}) {
                append_le(body_bytes, static_cast<int16_t>(std::lround(v / scale)));
            }
        }
    }
    out["root"] = base64(root_bytes);
    out["body"] = base64(body_bytes);
    out["body_scale"] = scale;
}

// Mean over joints of |p(t+1) - 2 p(t) + p(t-1)| * fps^2 per frame (metrics::dynamics_features).
json::Array mean_acceleration(const motion::Motion& m) {
    const std::vector<motion::Vec3> world = motion::forward_kinematics(m);
    std::vector<double> positions;
    positions.reserve(world.size() * 3);
    for (const motion::Vec3& p : world) positions.insert(positions.end(), {p.x, p.y, p.z});
    const size_t frames = static_cast<size_t>(m.frames());
    const size_t joints = static_cast<size_t>(m.joints());
    const std::vector<double> rows = metrics::dynamics_features(positions, frames, joints, m.fps);
    std::vector<double> means;
    for (size_t r = 0; r + 2 < frames; ++r) {
        double sum = 0;
        for (size_t j = 0; j < joints; ++j) sum += rows[r * 2 * joints + joints + j];
        means.push_back(rounded(sum / static_cast<double>(joints), 0.001));
    }
    json::Array out(frames);  // null at frame 0 and T-1: no second difference there
    for (size_t r = 0; r < means.size(); ++r) out[r + 1] = means[r];
    return out;
}

// Foot contacts by the rule the models learn them by (speed and height thresholds of the
// features), as runs of frames per contact joint. Empty, with `problem` set, for a skeleton
// without foot joints that find_contact_joints knows.
json::Array foot_contacts(const motion::Motion& m, std::string* problem) {
    motion::FeatureOptions options;
    options.fps = m.fps;
    Result<motion::FeatureLayout> layout = motion::make_layout(m.skeleton, options);
    if (!layout.ok()) {
        *problem = layout.status().message();
        return {};
    }
    Result<motion::EncodedMotion> encoded = motion::encode_motion(*layout, m);
    const motion::ChannelRange* range = layout->find_range("foot_contact");
    if (!encoded.ok() || range == nullptr) {
        *problem = encoded.ok() ? "no foot contact channels" : encoded.status().message();
        return {};
    }
    const std::vector<std::string>& names = layout->contact_joints;
    const size_t features = static_cast<size_t>(layout->feature_dim());
    // Arrays here are sized first and filled in place: GCC 12 at -O3 takes a push_back of a
    // fresh json::Value for a read of uninitialized memory (-Wmaybe-uninitialized).
    json::Array out(names.size());
    for (size_t k = 0; k < names.size(); ++k) {
        // find_contact_joints lists the left side's joints before the right side's.
        const std::string partner = motion::other_side_name(names[k]);
        const auto p = std::find(names.begin(), names.end(), partner);
        std::string side;
        if (partner != names[k] && p != names.end()) {
            side = static_cast<size_t>(p - names.begin()) > k ? "left" : "right";
        }
        std::vector<std::pair<int, int>> spans;
        int begin = -1;
        for (int t = 0; t <= encoded->frames; ++t) {
            const bool down = t < encoded->frames &&
                              encoded->features[static_cast<size_t>(t) * features +
                                                static_cast<size_t>(range->begin) + k] > 0.5f;
            if (down && begin < 0) begin = t;
            if (!down && begin >= 0) {
                spans.emplace_back(begin, t);
                begin = -1;
            }
        }
        json::Array runs(spans.size());
        for (size_t i = 0; i < spans.size(); ++i) {
            runs[i] = json::Array{spans[i].first, spans[i].second};
        }
        json::Object contact;
        contact["joint"] = names[k];
        contact["side"] = side;
        contact["runs"] = std::move(runs);
        out[k] = std::move(contact);
    }
    return out;
}

}  // namespace

std::vector<int> rescale_frames(const std::vector<int>& frames, double from_fps, double to_fps,
                                int count) {
    std::vector<int> out;
    for (int frame : frames) {
        const double at = std::abs(from_fps - to_fps) < 1e-9 ? frame : frame * to_fps / from_fps;
        out.push_back(std::clamp(static_cast<int>(std::lround(at)), 0, std::max(count - 1, 0)));
    }
    return out;
}

Result<json::Value> motion_page_data(const std::vector<PageMotion>& motions) {
    if (motions.empty()) return Status::invalid_argument("no motion to show");
    const double fps = motions.front().motion.fps;
    json::Array items(motions.size());  // sized first, as in foot_contacts
    for (size_t index = 0; index < motions.size(); ++index) {
        const PageMotion& pm = motions[index];
        const motion::Motion& m = pm.motion;
        if (std::abs(m.fps - fps) > 1e-6) {
            return Status::invalid_argument(pm.file + ": at " + std::to_string(m.fps) +
                                            " fps, the page plays at " + std::to_string(fps) +
                                            " (resample the motions to one rate first)");
        }
        if (m.frames() < 1) return Status::invalid_argument(pm.file + ": no frames");
        json::Object o;
        o["label"] = pm.label;
        o["file"] = pm.file;
        o["frames"] = m.frames();
        o["source_fps"] = pm.source_fps;
        o["source_frames"] = pm.source_frames;
        json::Array joints(m.skeleton.joints.size());
        json::Array parents(m.skeleton.joints.size());
        for (size_t j = 0; j < m.skeleton.joints.size(); ++j) {
            joints[j] = m.skeleton.joints[j].name;
            parents[j] = m.skeleton.joints[j].parent;
        }
        o["joints"] = std::move(joints);
        o["parents"] = std::move(parents);
        add_positions(m, o);
        std::string contact_problem;
        o["contacts"] = foot_contacts(m, &contact_problem);
        if (!contact_problem.empty()) {
            spdlog::warn("{}: no foot contacts to mark: {}", pm.file, contact_problem);
            o["contacts_problem"] = contact_problem;
        }
        o["acceleration"] = mean_acceleration(m);
        if (pm.keyframes) {
            json::Array keys(pm.keyframes->size());
            for (size_t i = 0; i < keys.size(); ++i) {
                const int frame = (*pm.keyframes)[i];
                if (frame < 0 || frame >= m.frames()) {
                    return Status::invalid_argument(
                        pm.keyframes_from + ": keyframe " + std::to_string(frame) + " is outside " +
                        pm.file + " (" + std::to_string(m.frames()) + " frames)");
                }
                keys[i] = frame;
            }
            o["keyframes"] = std::move(keys);
            o["keyframes_from"] = pm.keyframes_from;
        }
        items[index] = std::move(o);
    }
    json::Object data;
    data["format"] = 1;
    data["fps"] = fps;
    data["motions"] = std::move(items);
    return json::Value(std::move(data));
}

bool motion_page_available() { return !assets::motion_page_script().empty(); }

Result<std::string> motion_page_html(const std::vector<PageMotion>& motions,
                                     const MotionPageOptions& options) {
    if (!motion_page_available()) {
        return Status::unavailable(
            "this render was built without the motion page's script (three.js was not installed "
            "in examples/viewer/node_modules when it was built): run .ci/install, then .ci/build");
    }
    SB_ASSIGN_OR_RETURN(json::Value data, motion_page_data(motions));
    return fill_template(assets::motion_page_template(),
                         {{"TITLE", escape_html(options.title)},
                          {"SUBTITLE", escape_html(options.subtitle)},
                          {"STYLE", std::string(assets::page_style())},
                          {"DATA", json_for_script(data)},
                          {"SCRIPT", std::string(assets::motion_page_script())}});
}

Result<TransferKeyframes> read_transfer_keyframes(const std::filesystem::path& path) {
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, 1 << 20));
    // The last non-empty line: a --json transfer prints one object on one line.
    while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
    const size_t newline = text.rfind('\n');
    const std::string line = newline == std::string::npos ? text : text.substr(newline + 1);
    Result<json::Value> parsed = json::parse(line);
    if (!parsed.ok() || !parsed->is_object()) {
        return Status::invalid_argument(
            path.string() + ": not the JSON of `coordinator transfer --json` (" +
            (parsed.ok() ? "not an object" : parsed.status().message()) + ")");
    }
    const json::Value* output = parsed->find("output");
    const json::Value* frames = parsed->find("keyframe_frames");
    const json::Value* fps = parsed->find("fps_out");
    if (output == nullptr || !output->is_string() || fps == nullptr || !fps->is_number()) {
        return Status::invalid_argument(path.string() +
                                        ": no \"output\" and \"fps_out\"; is it the JSON of "
                                        "`coordinator transfer --json`?");
    }
    if (frames == nullptr || !frames->is_array()) {
        return Status::invalid_argument(
            path.string() +
            ": no \"keyframe_frames\" (written by an older coordinator? run the transfer again "
            "with --json)");
    }
    TransferKeyframes out;
    out.output = output->as_string();
    out.fps = fps->as_double();
    for (const json::Value& v : frames->as_array()) {
        if (!v.is_int()) {
            return Status::invalid_argument(path.string() +
                                            ": keyframe_frames holds a non-integer");
        }
        out.frames.push_back(static_cast<int>(v.as_int()));
    }
    return out;
}

}  // namespace sb::viewer
