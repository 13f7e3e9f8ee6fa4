#include "examples/render/figure.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <optional>
#include <set>

#include "common/motion/rotation.h"

namespace sb::render {
namespace {

using motion::Vec3;

constexpr Color kBackground{250, 250, 247};
constexpr Color kInk{40, 40, 48};
constexpr Color kFaint{200, 200, 196};
constexpr Color kLeftLimb{45, 105, 210};
constexpr Color kRightLimb{225, 85, 40};
constexpr Color kSpineColor{70, 70, 82};
constexpr Color kKeyframePanel{255, 240, 190};
constexpr Color kKeyframeMark{215, 150, 0};

const std::vector<Color>& palette() {
    static const std::vector<Color> kPalette = {{31, 119, 180},  {214, 39, 40},   {44, 160, 44},
                                                {255, 127, 14},  {148, 103, 189}, {140, 86, 75},
                                                {227, 119, 194}, {23, 190, 207}};
    return kPalette;
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

enum class Side { kLeft, kRight, kCentre };

Side side_of(const std::string& joint_name) {
    std::string n = lower(joint_name);
    if (n.find("left") != std::string::npos || n.rfind("l_", 0) == 0) return Side::kLeft;
    if (n.find("right") != std::string::npos || n.rfind("r_", 0) == 0) return Side::kRight;
    return Side::kCentre;
}

// Joint positions and end-site positions of one frame, world metres.
struct Pose {
    std::vector<Vec3> joints;
    std::vector<std::optional<Vec3>> ends;
};

Pose pose_at(const motion::Motion& m, int frame) {
    Pose p;
    p.joints = motion::forward_kinematics_frame(m, frame);
    std::vector<motion::Quat> rotations = motion::world_rotations_frame(m, frame);
    p.ends.resize(p.joints.size());
    for (size_t j = 0; j < p.joints.size(); ++j) {
        const auto& end = m.skeleton.joints[j].end_site;
        if (end) p.ends[j] = p.joints[j] + motion::rotate(rotations[j], *end);
    }
    return p;
}

// The horizontal direction a motion faces over `frames`: from the hip joints when the rig has
// them, else from the root's travel, else +Z.
Vec3 facing(const motion::Motion& m, const std::vector<int>& frames) {
    int left = -1, right = -1;
    for (int j = 0; j < m.joints(); ++j) {
        std::string n = lower(m.skeleton.joints[static_cast<size_t>(j)].name);
        if (n.find("upleg") != std::string::npos || n.find("thigh") != std::string::npos ||
            n.find("hip") != std::string::npos) {
            Side s = side_of(m.skeleton.joints[static_cast<size_t>(j)].name);
            if (s == Side::kLeft && left < 0) left = j;
            if (s == Side::kRight && right < 0) right = j;
        }
    }
    Vec3 sum;
    if (left >= 0 && right >= 0) {
        for (int f : frames) {
            std::vector<Vec3> p = motion::forward_kinematics_frame(m, f);
            Vec3 across = p[static_cast<size_t>(left)] - p[static_cast<size_t>(right)];
            Vec3 forward = motion::cross(across, {0, 1, 0});
            forward.y = 0;
            sum += motion::normalized(forward);
        }
    }
    if (motion::norm(sum) < 1e-6 && !frames.empty()) {
        sum = m.root_position[static_cast<size_t>(frames.back())] -
              m.root_position[static_cast<size_t>(frames.front())];
        sum.y = 0;
    }
    if (motion::norm(sum) < 1e-6) return {0, 0, 1};
    return motion::normalized(sum);
}

struct Bone {
    Vec3 a, b;
    Side side;
};

std::vector<Bone> bones_of(const motion::Motion& m, const Pose& p) {
    std::vector<Bone> bones;
    for (size_t j = 0; j < p.joints.size(); ++j) {
        const motion::Joint& joint = m.skeleton.joints[j];
        Side side = side_of(joint.name);
        if (joint.parent >= 0) {
            bones.push_back({p.joints[static_cast<size_t>(joint.parent)], p.joints[j], side});
        }
        if (p.ends[j] && lower(joint.name).find("head") == std::string::npos) {
            bones.push_back({p.joints[j], *p.ends[j], side});
        }
    }
    return bones;
}

// Draws one pose. `to_screen` maps world points to pixels; `toward_viewer` orders the bones so
// that the far side is drawn first and paler.
template <typename ToScreen>
void draw_pose(Canvas& canvas, const motion::Motion& m, const Pose& pose, const Vec3& toward_viewer,
               double pixels_per_metre, ToScreen to_screen) {
    std::vector<Bone> bones = bones_of(m, pose);
    std::sort(bones.begin(), bones.end(), [&](const Bone& x, const Bone& y) {
        return motion::dot(x.a + x.b, toward_viewer) < motion::dot(y.a + y.b, toward_viewer);
    });
    const double width = std::max(2.0, pixels_per_metre * 0.032);
    double centre_depth = motion::dot(pose.joints[0], toward_viewer);
    for (const Bone& bone : bones) {
        Color c = bone.side == Side::kLeft    ? kLeftLimb
                  : bone.side == Side::kRight ? kRightLimb
                                              : kSpineColor;
        double depth = motion::dot((bone.a + bone.b) * 0.5, toward_viewer) - centre_depth;
        if (depth < -0.03) c = mix(c, kBackground, 0.45);  // the far side
        auto [x0, y0] = to_screen(bone.a);
        auto [x1, y1] = to_screen(bone.b);
        canvas.line(x0, y0, x1, y1, width, c);
    }
    for (size_t j = 0; j < pose.joints.size(); ++j) {
        auto [x, y] = to_screen(pose.joints[j]);
        canvas.disc(x, y, width * 0.55, kInk, 0.8);
    }
    // The head: a ring around the middle of the head bone (or the head joint).
    for (size_t j = 0; j < pose.joints.size(); ++j) {
        if (lower(m.skeleton.joints[j].name) != "head") continue;
        Vec3 centre = pose.joints[j];
        double radius = 0.09;
        if (pose.ends[j]) {
            centre = (pose.joints[j] + *pose.ends[j]) * 0.5;
            radius = std::max(0.06, motion::norm(*pose.ends[j] - pose.joints[j]) * 0.55);
        }
        auto [x, y] = to_screen(centre);
        canvas.disc(x, y, radius * pixels_per_metre, kBackground);
        canvas.ring(x, y, radius * pixels_per_metre, width * 0.8, kSpineColor);
    }
}

std::string frame_label(int frame, double fps) {
    char text[48];
    std::snprintf(text, sizeof(text), "%d  %.1fs", frame, frame / fps);
    return text;
}

std::string fit_label(const std::string& label, size_t max_chars) {
    return label.size() <= max_chars ? label : label.substr(0, max_chars - 2) + "..";
}

double lm_fps(const std::vector<LabeledMotion>& motions) {
    return motions.empty() ? 30.0 : motions.front().motion->fps;
}

}  // namespace

std::vector<int> evenly_spaced_frames(int frames, int count) {
    std::vector<int> out;
    if (frames <= 0 || count <= 0) return out;
    if (count == 1 || frames == 1) return {0};
    for (int i = 0; i < count; ++i) {
        int f = static_cast<int>(std::lround(static_cast<double>(i) * (frames - 1) / (count - 1)));
        if (out.empty() || out.back() != f) out.push_back(f);
    }
    return out;
}

Status StripOptions::validate() const {
    if (frames.empty() && (count < 1 || count > 64)) {
        return Status::invalid_argument("--count " + std::to_string(count) +
                                        " is outside [1, 64] poses per row");
    }
    if (frames.size() > 64) {
        return Status::invalid_argument("--frames lists " + std::to_string(frames.size()) +
                                        " frames; at most 64 fit in a strip");
    }
    for (int f : frames) {
        if (f < 0)
            return Status::invalid_argument("--frames: frame " + std::to_string(f) +
                                            " is negative (frames count from 0)");
    }
    if (!(pixels_per_metre >= 20 && pixels_per_metre <= 1000)) {
        return Status::invalid_argument("--scale must be in [20, 1000] pixels per metre");
    }
    return {};
}

Status PathOptions::validate() const {
    if (size < 200 || size > 4000) {
        return Status::invalid_argument("--size " + std::to_string(size) +
                                        " is outside [200, 4000] pixels");
    }
    return {};
}

Result<Canvas> render_strip(const std::vector<LabeledMotion>& motions,
                            const StripOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    if (motions.empty()) return Status::invalid_argument("a strip needs at least one motion");
    int longest = 0;
    for (const LabeledMotion& lm : motions) longest = std::max(longest, lm.motion->frames());
    std::vector<int> frames = options.frames;
    if (frames.empty()) {
        frames = options.keyframes.empty() ? evenly_spaced_frames(longest, options.count)
                                           : options.keyframes;
    }
    bool any = false;
    for (int f : frames) any = any || f < longest;
    if (!any) {
        return Status::invalid_argument(
            "none of the requested frames exists: the longest motion "
            "has " +
            std::to_string(longest) + " frames");
    }
    const std::set<int> keyframes(options.keyframes.begin(), options.keyframes.end());
    const double ppm = options.pixels_per_metre;

    // Pose every panel first: the scale and the panel size are shared by all rows.
    struct Row {
        Vec3 forward, toward_viewer;
        std::vector<std::optional<Pose>> poses;
    };
    std::vector<Row> rows;
    double top = 1.0, bottom = 0.0, half_width = 0.3;
    for (const LabeledMotion& lm : motions) {
        const motion::Motion& m = *lm.motion;
        std::vector<int> present;
        for (int f : frames) {
            if (f < m.frames()) present.push_back(f);
        }
        Row row;
        row.forward = facing(m, present);
        row.toward_viewer = motion::cross(row.forward, {0, 1, 0});  // the figure's right
        for (int f : frames) {
            if (f >= m.frames()) {
                row.poses.emplace_back();
                continue;
            }
            Pose p = pose_at(m, f);
            Vec3 root = p.joints[0];
            auto extend = [&](const Vec3& q) {
                top = std::max(top, q.y);
                bottom = std::min(bottom, q.y);
                half_width = std::max(half_width, std::abs(motion::dot(q - root, row.forward)));
            };
            for (const Vec3& q : p.joints) extend(q);
            for (const auto& e : p.ends) {
                if (e) extend(*e);
            }
            row.poses.push_back(std::move(p));
        }
        rows.push_back(std::move(row));
    }
    top += 0.1;  // room for the head ring
    half_width = std::min(half_width + 0.08, 1.5);

    const int scale_text = 2;
    const int pad = 12;
    int label_chars = 5;
    for (const LabeledMotion& lm : motions) {
        label_chars = std::max(label_chars, static_cast<int>(fit_label(lm.label, 18).size()));
    }
    const int label_w =
        Canvas::text_width(std::string(static_cast<size_t>(label_chars), 'M'), scale_text) +
        2 * pad;
    const int panel_w = std::max(Canvas::text_width(frame_label(longest, lm_fps(motions)), 1) + 12,
                                 static_cast<int>(std::ceil(2 * half_width * ppm)) + 12);
    const int panel_h = static_cast<int>(std::ceil((top - bottom) * ppm)) + 24;
    const int title_h = options.title.empty() ? 0 : Canvas::text_height(scale_text) + 2 * pad;
    const int header_h = Canvas::text_height(1) + 14;
    const int row_gap = 8;
    const int n = static_cast<int>(frames.size());
    const int width = label_w + n * panel_w + pad;
    const int height =
        title_h + header_h + static_cast<int>(rows.size()) * (panel_h + row_gap) + pad;
    Canvas canvas(width, height, kBackground);
    if (!options.title.empty()) canvas.text(pad, pad, options.title, scale_text, kInk);

    // Frame numbers (and seconds) above the columns; keyframe columns highlighted.
    const double fps = lm_fps(motions);
    const int header_y = title_h + 4;
    canvas.text(pad, header_y, "frame", 1, kInk);
    for (int i = 0; i < n; ++i) {
        int x = label_w + i * panel_w;
        std::string text = frame_label(frames[static_cast<size_t>(i)], fps);
        canvas.text(x + (panel_w - Canvas::text_width(text, 1)) / 2, header_y, text, 1, kInk);
    }

    for (size_t r = 0; r < rows.size(); ++r) {
        const Row& row = rows[r];
        const motion::Motion& m = *motions[r].motion;
        const int y0 = title_h + header_h + static_cast<int>(r) * (panel_h + row_gap);
        std::string label = fit_label(motions[r].label, 18);
        canvas.text(pad, y0 + (panel_h - Canvas::text_height(scale_text)) / 2, label, scale_text,
                    kInk);
        for (int i = 0; i < n; ++i) {
            const int x0 = label_w + i * panel_w;
            const int frame = frames[static_cast<size_t>(i)];
            const bool key = keyframes.count(frame) > 0;
            canvas.fill_rect(x0 + 1, y0, panel_w - 2, panel_h,
                             key ? kKeyframePanel : Color{243, 243, 238});
            if (key) {
                canvas.stroke_rect(x0 + 1, y0, panel_w - 2, panel_h, 2, kKeyframeMark);
                canvas.text(x0 + 6, y0 + 6, "KEY", 1, kKeyframeMark);
            }
            const double ground = y0 + panel_h - 12 + bottom * ppm;
            const double centre_x = x0 + panel_w / 2.0;
            canvas.line(x0 + 6, ground, x0 + panel_w - 6, ground, 1.5, kFaint);
            if (!row.poses[static_cast<size_t>(i)]) {
                std::string text = "(ends at " + std::to_string(m.frames()) + ")";
                canvas.text(x0 + (panel_w - Canvas::text_width(text, 1)) / 2, y0 + panel_h / 2,
                            text, 1, kFaint);
                continue;
            }
            const Pose& pose = *row.poses[static_cast<size_t>(i)];
            const Vec3 root = pose.joints[0];
            auto to_screen = [&](const Vec3& q) {
                double sx = centre_x + motion::dot(q - root, row.forward) * ppm;
                double sy = ground - q.y * ppm;
                return std::pair<double, double>{sx, sy};
            };
            // A soft shadow under the pelvis.
            for (int k = 0; k < 3; ++k) {
                double w = (0.22 - 0.05 * k) * ppm;
                canvas.line(centre_x - w, ground + 1, centre_x + w, ground + 1, 3.0,
                            Color{190, 190, 184}, 0.35);
            }
            draw_pose(canvas, m, pose, row.toward_viewer, ppm, to_screen);
        }
    }
    return canvas;
}

Result<Canvas> render_paths(const std::vector<LabeledMotion>& motions, const PathOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    if (motions.empty()) return Status::invalid_argument("a path plot needs at least one motion");
    double x_min = 1e300, x_max = -1e300, z_min = 1e300, z_max = -1e300;
    for (const LabeledMotion& lm : motions) {
        for (const Vec3& p : lm.motion->root_position) {
            x_min = std::min(x_min, p.x);
            x_max = std::max(x_max, p.x);
            z_min = std::min(z_min, p.z);
            z_max = std::max(z_max, p.z);
        }
    }
    const int size = options.size;
    const int scale_text = 2;
    const int pad = 16;
    const int title_h = options.title.empty() ? 0 : Canvas::text_height(scale_text) + 2 * pad;
    const double span = std::max({x_max - x_min, z_max - z_min, 1.0}) + 1.0;  // 0.5 m margins
    const double plot = size - 2 * pad;
    const double ppm = plot / span;
    const double cx = (x_min + x_max) / 2, cz = (z_min + z_max) / 2;
    const double ox = pad + plot / 2, oy = title_h + pad + plot / 2;
    auto to_screen = [&](double x, double z) {
        // Seen from above: +x to the right, +z down the page.
        return std::pair<double, double>{ox + (x - cx) * ppm, oy + (z - cz) * ppm};
    };
    Canvas canvas(size, size + title_h, kBackground);
    if (!options.title.empty()) canvas.text(pad, pad, options.title, scale_text, kInk);

    // Grid: a step of 1, 2, 5, 10 ... metres so that about 4-12 lines cross the plot.
    double step = 1;
    for (double candidate : {1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0}) {
        step = candidate;
        if (span / step <= 12) break;
    }
    for (double g = std::floor((cx - span / 2) / step) * step; g <= cx + span / 2; g += step) {
        auto [x, y] = to_screen(g, 0);
        (void)y;
        canvas.line(x, title_h + pad, x, title_h + pad + plot, 1.0, Color{225, 225, 220});
    }
    for (double g = std::floor((cz - span / 2) / step) * step; g <= cz + span / 2; g += step) {
        auto [x, y] = to_screen(0, g);
        (void)x;
        canvas.line(pad, y, pad + plot, y, 1.0, Color{225, 225, 220});
    }
    canvas.stroke_rect(pad, title_h + pad, static_cast<int>(plot), static_cast<int>(plot), 1,
                       kFaint);
    {
        // Scale bar.
        double bar = step * ppm;
        double x = pad + 12, y = title_h + pad + plot - 16;
        canvas.line(x, y, x + bar, y, 2.0, kInk);
        canvas.line(x, y - 4, x, y + 4, 2.0, kInk);
        canvas.line(x + bar, y - 4, x + bar, y + 4, 2.0, kInk);
        char text[32];
        std::snprintf(text, sizeof(text), "%g m", step);
        canvas.text(static_cast<int>(x + bar + 8), static_cast<int>(y - 6), text, 2, kInk);
    }

    for (size_t i = 0; i < motions.size(); ++i) {
        const motion::Motion& m = *motions[i].motion;
        Color c = palette()[i % palette().size()];
        const auto& path = m.root_position;
        for (size_t f = 1; f < path.size(); ++f) {
            auto [x0, y0] = to_screen(path[f - 1].x, path[f - 1].z);
            auto [x1, y1] = to_screen(path[f].x, path[f].z);
            canvas.line(x0, y0, x1, y1, 2.5, c, 0.9);
        }
        if (path.empty()) continue;
        auto [sx, sy] = to_screen(path.front().x, path.front().z);
        canvas.disc(sx, sy, 5, c);
        // An arrowhead at the end, along the last half second of travel.
        size_t back = std::min(path.size() - 1, static_cast<size_t>(std::max(1.0, m.fps / 2)));
        const Vec3& end = path.back();
        const Vec3& before = path[path.size() - 1 - back];
        auto [ex, ey] = to_screen(end.x, end.z);
        double dx = end.x - before.x, dz = end.z - before.z;
        double len = std::hypot(dx, dz);
        if (len > 1e-6) {
            dx /= len;
            dz /= len;
            for (double side : {-1.0, 1.0}) {
                double ax = ex - 12 * dx + side * 6 * -dz;
                double ay = ey - 12 * dz + side * 6 * dx;
                canvas.line(ex, ey, ax, ay, 2.5, c);
            }
        }
        for (int k : options.keyframes) {
            if (k < 0 || k >= m.frames()) continue;
            auto [kx, ky] =
                to_screen(path[static_cast<size_t>(k)].x, path[static_cast<size_t>(k)].z);
            canvas.ring(kx, ky, 4.5, 1.8, kKeyframeMark);
        }
    }

    // Legend, top left inside the plot.
    int lx = pad + 10, ly = title_h + pad + 10;
    int legend_w = 0;
    for (const LabeledMotion& lm : motions) {
        legend_w = std::max(legend_w, Canvas::text_width(fit_label(lm.label, 28), scale_text));
    }
    int line_h = Canvas::text_height(scale_text) + 8;
    canvas.fill_rect(lx - 6, ly - 6, legend_w + 48, static_cast<int>(motions.size()) * line_h + 8,
                     Color{255, 255, 255}, 0.85);
    for (size_t i = 0; i < motions.size(); ++i) {
        Color c = palette()[i % palette().size()];
        int y = ly + static_cast<int>(i) * line_h;
        canvas.line(lx, y + 7, lx + 24, y + 7, 3.0, c);
        canvas.text(lx + 32, y, fit_label(motions[i].label, 28), scale_text, kInk);
    }
    return canvas;
}

}  // namespace sb::render
