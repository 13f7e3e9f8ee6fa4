#include <png.h>

#include <catch2/catch.hpp>
#include <fstream>

#include "common/motion/bvh.h"
#include "examples/render/canvas.h"
#include "examples/render/figure.h"
#include "examples/synth_motion/gait.h"
#include "tests/test_support.h"

namespace {

// A PNG read back through libpng's simplified API, as RGB.
struct Image {
    int width = 0;
    int height = 0;
    std::vector<uint8_t> rgb;
    sb::render::Color at(int x, int y) const {
        size_t i =
            (static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)) * 3;
        return {rgb[i], rgb[i + 1], rgb[i + 2]};
    }
};

Image read_png(const std::filesystem::path& path) {
    png_image image{};
    image.version = PNG_IMAGE_VERSION;
    REQUIRE(png_image_begin_read_from_file(&image, path.c_str()) != 0);
    image.format = PNG_FORMAT_RGB;
    Image out;
    out.width = static_cast<int>(image.width);
    out.height = static_cast<int>(image.height);
    out.rgb.resize(PNG_IMAGE_SIZE(image));
    REQUIRE(png_image_finish_read(&image, nullptr, out.rgb.data(), 0, nullptr) != 0);
    return out;
}

bool same(sb::render::Color a, sb::render::Color b) {
    return a.r == b.r && a.g == b.g && a.b == b.b;
}

constexpr sb::render::Color kPanel{243, 243, 238};
constexpr sb::render::Color kKeyPanel{255, 240, 190};

// Column ranges [x0, x1) of the panels a strip row has at height y: runs of panel background
// at least 30 pixels wide (figures interrupt a run, so scan near the panel's top edge).
std::vector<std::pair<int, int>> panels_at(const sb::render::Canvas& c, int y) {
    std::vector<std::pair<int, int>> runs;
    int start = -1;
    for (int x = 0; x <= c.width(); ++x) {
        bool panel =
            x < c.width() && (same(c.pixel(x, y), kPanel) || same(c.pixel(x, y), kKeyPanel));
        if (panel && start < 0) start = x;
        if (!panel && start >= 0) {
            if (x - start >= 30) runs.push_back({start, x});
            start = -1;
        }
    }
    return runs;
}

// The first y at which a scan finds panels, from the top.
int first_panel_row(const sb::render::Canvas& c) {
    for (int y = 0; y < c.height(); ++y) {
        if (!panels_at(c, y).empty()) return y;
    }
    return -1;
}

// Pixels close to `c` (anti-aliasing blends edges) inside [x0, x1) x [y0, y1).
int count_near(const Image& img, sb::render::Color c, int x0, int y0, int x1, int y1) {
    int n = 0;
    for (int y = y0; y < y1; ++y) {
        for (int x = x0; x < x1; ++x) {
            sb::render::Color p = img.at(x, y);
            n += std::abs(p.r - c.r) + std::abs(p.g - c.g) + std::abs(p.b - c.b) < 30 ? 1 : 0;
        }
    }
    return n;
}

sb::motion::Motion walk(const std::string& style, int frames) {
    sb::synth::WalkOptions o;
    o.style = style;
    o.frames = frames;
    auto w = sb::synth::generate_walk(o);
    REQUIRE(w.ok());
    return std::move(w->motion);
}

sb::test::ProcessResult render(std::vector<std::string> args) {
    args.insert(args.begin(), sb::test::executable("render").string());
    return sb::test::run_process(args);
}

constexpr sb::render::Color kLeftLimb{45, 105, 210};
constexpr sb::render::Color kRightLimb{225, 85, 40};
constexpr sb::render::Color kKeyframeMark{215, 150, 0};

}  // namespace

TEST_CASE("canvas: PNG bytes read back as the same pixels", "[render]") {
    sb::render::Canvas canvas(37, 21, {10, 20, 30});
    canvas.line(2, 3, 30, 18, 3, {250, 0, 0});
    canvas.disc(30, 5, 4, {0, 250, 0});
    canvas.text(1, 12, "Ab3", 1, {255, 255, 255});
    sb::test::TempDir dir;
    REQUIRE(sb::render::write_png(dir / "c.png", canvas).ok());
    Image img = read_png(dir / "c.png");
    REQUIRE(img.width == 37);
    REQUIRE(img.height == 21);
    CHECK(img.rgb == canvas.rgb());
    // The drawing changed pixels where it drew and nowhere else.
    CHECK(same(img.at(16, 10), {250, 0, 0}));     // on the line
    CHECK(same(img.at(30, 5), {0, 250, 0}));      // the disc's centre
    CHECK(same(img.at(35, 19), {10, 20, 30}));    // untouched corner
    CHECK(same(img.at(1, 12), {10, 20, 30}));     // top-left pixel of 'A' is off...
    CHECK(same(img.at(2, 12), {255, 255, 255}));  // ...its top bar is on
}

TEST_CASE("canvas: writing into a missing directory is an error naming the file", "[render]") {
    sb::render::Canvas canvas(4, 4, {});
    auto s = sb::render::write_png("/nonexistent-dir/x.png", canvas);
    REQUIRE_FALSE(s.ok());
    CHECK(s.message().find("/nonexistent-dir/x.png") != std::string::npos);
}

TEST_CASE("render strip: rows and frames set the size, figures are drawn in their panels",
          "[render]") {
    sb::motion::Motion neutral = walk("neutral", 90);
    sb::motion::Motion sneaky = walk("sneaky", 60);
    sb::render::StripOptions options;
    options.frames = {0, 30, 75};
    auto one = sb::render::render_strip({{"neutral", &neutral}}, options);
    auto two = sb::render::render_strip({{"neutral", &neutral}, {"sneaky", &sneaky}}, options);
    REQUIRE(one.ok());
    REQUIRE(two.ok());
    CHECK(two->height() > one->height() + 150);  // a second row of standing-height figures
    int top = first_panel_row(*two);
    REQUIRE(top >= 0);
    CHECK(panels_at(*two, top + 3).size() == 3);
    options.frames = {0, 30, 60, 75};
    auto wider = sb::render::render_strip({{"neutral", &neutral}}, options);
    REQUIRE(wider.ok());
    CHECK(panels_at(*wider, first_panel_row(*wider) + 3).size() == 4);

    // Through the program, and back through libpng: the same picture.
    sb::test::TempDir dir;
    REQUIRE(sb::motion::write_bvh(dir / "n.bvh", neutral).ok());
    REQUIRE(sb::motion::write_bvh(dir / "s.bvh", sneaky).ok());
    auto r = render({"strip", "--out", (dir / "strip.png").string(), "--motion",
                     (dir / "n.bvh").string(), "--motion", (dir / "s.bvh").string(), "--label",
                     "neutral", "--label", "sneaky", "--frames", "0,30,75"});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    Image img = read_png(dir / "strip.png");
    REQUIRE(img.width == two->width());
    REQUIRE(img.height == two->height());
    // Each panel of the first row holds a figure in both limb colours; the sneaky row's third
    // panel (frame 75, past its 60 frames) holds none.
    auto panels = panels_at(*two, top + 3);
    const int row_h = img.height / 2;
    // Seen from the right, the left limbs are the far side, drawn paler.
    const sb::render::Color far_left = sb::render::mix(kLeftLimb, {250, 250, 247}, 0.45);
    for (const auto& [x0, x1] : panels) {
        CHECK(count_near(img, far_left, x0, top, x1, row_h) +
                  count_near(img, kLeftLimb, x0, top, x1, row_h) >
              20);
        CHECK(count_near(img, kRightLimb, x0, top, x1, row_h) > 20);
    }
    CHECK(count_near(img, kRightLimb, panels[1].first, row_h, panels[1].second, img.height) > 20);
    CHECK(count_near(img, kRightLimb, panels[2].first, row_h, panels[2].second, img.height) == 0);
    CHECK(count_near(img, far_left, panels[2].first, row_h, panels[2].second, img.height) == 0);
    CHECK(count_near(img, kKeyframeMark, 0, 0, img.width, img.height) == 0);
}

TEST_CASE("render strip: keyframes are highlighted, and drawn when no frames are given",
          "[render]") {
    sb::motion::Motion m = walk("proud", 100);
    sb::render::StripOptions options;
    options.keyframes = {10, 50, 90};
    auto strip = sb::render::render_strip({{"proud", &m}}, options);
    REQUIRE(strip.ok());
    int marked = 0;
    for (int y = 0; y < strip->height(); ++y) {
        for (int x = 0; x < strip->width(); ++x) marked += same(strip->pixel(x, y), kKeyframeMark);
    }
    CHECK(marked > 300);  // three framed panels
    int top = first_panel_row(*strip);
    auto panels = panels_at(*strip, top + 3);
    REQUIRE(panels.size() == 3);
    for (const auto& [x0, x1] : panels) CHECK(same(strip->pixel(x0 + 4, top + 3), kKeyPanel));
    // Keyframes among other frames: only their panels are marked.
    options.frames = {0, 50, 99};
    auto mixed = sb::render::render_strip({{"proud", &m}}, options);
    REQUIRE(mixed.ok());
    top = first_panel_row(*mixed);
    panels = panels_at(*mixed, top + 3);
    REQUIRE(panels.size() == 3);
    CHECK(same(mixed->pixel(panels[0].first + 4, top + 3), kPanel));
    CHECK(same(mixed->pixel(panels[1].first + 4, top + 3), kKeyPanel));
    CHECK(same(mixed->pixel(panels[2].first + 4, top + 3), kPanel));
}

TEST_CASE("render paths: a square plot with every path in its colour", "[render]") {
    sb::motion::Motion a = walk("neutral", 200);
    sb::motion::Motion b = walk("tired", 200);
    sb::test::TempDir dir;
    REQUIRE(sb::motion::write_bvh(dir / "a.bvh", a).ok());
    REQUIRE(sb::motion::write_bvh(dir / "b.bvh", b).ok());
    auto r =
        render({"paths", "--out", (dir / "p.png").string(), "--motion", (dir / "a.bvh").string(),
                "--motion", (dir / "b.bvh").string(), "--size", "400", "--keyframes", "50"});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    Image img = read_png(dir / "p.png");
    CHECK(img.width == 400);
    CHECK(img.height == 400);
    CHECK(count_near(img, {31, 119, 180}, 0, 0, 400, 400) > 100);  // first path
    CHECK(count_near(img, {214, 39, 40}, 0, 0, 400, 400) > 100);   // second path
    CHECK(count_near(img, kKeyframeMark, 0, 0, 400, 400) > 10);
}

TEST_CASE("render: bad input exits with a clear error and writes nothing", "[render]") {
    sb::test::TempDir dir;
    sb::motion::Motion m = walk("neutral", 40);
    REQUIRE(sb::motion::write_bvh(dir / "m.bvh", m).ok());
    std::ofstream(dir / "broken.bvh") << "HIERARCHY\nROOT Hips\n{\n";
    std::string out = (dir / "o.png").string(), motion = (dir / "m.bvh").string();
    struct Case {
        std::vector<std::string> args;
        int exit_code;
        std::string message;
    };
    std::vector<Case> cases = {
        {{"strip", "--out", out, "--motion", motion, "--motion", (dir / "broken.bvh").string()},
         1,
         "broken.bvh"},
        {{"strip", "--out", out, "--motion", motion, "--frames", "0,x"},
         2,
         "--frames: 'x' is not a frame number"},
        {{"strip", "--out", out, "--motion", motion, "--frames", "500"},
         1,
         "none of the requested frames exists"},
        {{"paths", "--out", out, "--motion", motion, "--label", "a", "--label", "b"},
         2,
         "2 labels for 1 motions"},
        {{"strip", "--out", (dir / "no" / "o.png").string(), "--motion", motion},
         1,
         "cannot write the PNG"},
    };
    for (const Case& c : cases) {
        auto r = render(c.args);
        INFO(r.err);
        CHECK(r.exit_code == c.exit_code);
        CHECK(r.err.find(c.message) != std::string::npos);
    }
    CHECK_FALSE(std::filesystem::exists(out));
}
