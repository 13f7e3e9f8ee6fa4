#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/status.h"

// A small RGB raster with anti-aliased drawing (lines, discs, rings, rectangles, bitmap text)
// and PNG output through libpng. Coordinates are pixels, x to the right, y down; a pixel's
// centre is at (i + 0.5, j + 0.5).
namespace sb::render {

struct Color {
    uint8_t r = 0;
    uint8_t g = 0;
    uint8_t b = 0;
};

// Mixes `a` toward `b` by `t` in [0, 1] (0 gives a).
Color mix(Color a, Color b, double t);

class Canvas {
public:
    Canvas(int width, int height, Color background);

    int width() const { return width_; }
    int height() const { return height_; }
    Color pixel(int x, int y) const;
    // [height * width * 3] bytes, rows top to bottom.
    const std::vector<uint8_t>& rgb() const { return rgb_; }

    // Blends `color` into one pixel with coverage `alpha` in [0, 1]; outside pixels are ignored.
    void blend(int x, int y, Color color, double alpha);
    // A segment of `width` pixels with round caps.
    void line(double x0, double y0, double x1, double y1, double width, Color color,
              double alpha = 1.0);
    void disc(double cx, double cy, double radius, Color color, double alpha = 1.0);
    void ring(double cx, double cy, double radius, double width, Color color, double alpha = 1.0);
    // Axis-aligned, in whole pixels: [x, x + w) x [y, y + h).
    void fill_rect(int x, int y, int w, int h, Color color, double alpha = 1.0);
    void stroke_rect(int x, int y, int w, int h, int width, Color color);
    // Text in the built-in 5x7 font, each font pixel drawn as `scale` x `scale` pixels, with its
    // top-left corner at (x, y). Returns the width drawn.
    int text(int x, int y, std::string_view s, int scale, Color color);
    static int text_width(std::string_view s, int scale);
    static int text_height(int scale);

private:
    // Calls `coverage(px, py)` for every pixel centre in the box and blends what it returns.
    template <typename Coverage>
    void shade(double x_min, double y_min, double x_max, double y_max, Color color, double alpha,
               Coverage coverage);

    int width_;
    int height_;
    std::vector<uint8_t> rgb_;
};

// The canvas as PNG bytes (8-bit RGB, no interlace).
Result<std::string> encode_png(const Canvas& canvas);
// Writes the PNG atomically (a temporary file renamed over `path`).
Status write_png(const std::filesystem::path& path, const Canvas& canvas);

}  // namespace sb::render
