#include "examples/render/canvas.h"

#include <png.h>

#include <algorithm>
#include <cmath>
#include <csetjmp>

#include "common/util/fs.h"
#include "examples/render/font.h"

namespace sb::render {

Color mix(Color a, Color b, double t) {
    t = std::clamp(t, 0.0, 1.0);
    auto channel = [t](uint8_t x, uint8_t y) {
        return static_cast<uint8_t>(std::lround(x + (y - x) * t));
    };
    return {channel(a.r, b.r), channel(a.g, b.g), channel(a.b, b.b)};
}

Canvas::Canvas(int width, int height, Color background)
    : width_(std::max(width, 1)), height_(std::max(height, 1)) {
    rgb_.resize(static_cast<size_t>(width_) * static_cast<size_t>(height_) * 3);
    for (size_t i = 0; i < rgb_.size(); i += 3) {
        rgb_[i] = background.r;
        rgb_[i + 1] = background.g;
        rgb_[i + 2] = background.b;
    }
}

Color Canvas::pixel(int x, int y) const {
    if (x < 0 || y < 0 || x >= width_ || y >= height_) return {};
    size_t i = (static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x)) * 3;
    return {rgb_[i], rgb_[i + 1], rgb_[i + 2]};
}

void Canvas::blend(int x, int y, Color color, double alpha) {
    if (x < 0 || y < 0 || x >= width_ || y >= height_ || !(alpha > 0)) return;
    alpha = std::min(alpha, 1.0);
    size_t i = (static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x)) * 3;
    Color mixed = mix({rgb_[i], rgb_[i + 1], rgb_[i + 2]}, color, alpha);
    rgb_[i] = mixed.r;
    rgb_[i + 1] = mixed.g;
    rgb_[i + 2] = mixed.b;
}

template <typename Coverage>
void Canvas::shade(double x_min, double y_min, double x_max, double y_max, Color color,
                   double alpha, Coverage coverage) {
    if (!std::isfinite(x_min) || !std::isfinite(y_min) || !std::isfinite(x_max) ||
        !std::isfinite(y_max)) {
        return;
    }
    int i0 = std::max(0, static_cast<int>(std::floor(x_min)));
    int j0 = std::max(0, static_cast<int>(std::floor(y_min)));
    int i1 = std::min(width_ - 1, static_cast<int>(std::ceil(x_max)));
    int j1 = std::min(height_ - 1, static_cast<int>(std::ceil(y_max)));
    for (int j = j0; j <= j1; ++j) {
        for (int i = i0; i <= i1; ++i) {
            double c = coverage(i + 0.5, j + 0.5);
            if (c > 0) blend(i, j, color, alpha * std::min(c, 1.0));
        }
    }
}

void Canvas::line(double x0, double y0, double x1, double y1, double width, Color color,
                  double alpha) {
    double half = width / 2;
    double dx = x1 - x0;
    double dy = y1 - y0;
    double length_sq = dx * dx + dy * dy;
    shade(std::min(x0, x1) - half - 1, std::min(y0, y1) - half - 1, std::max(x0, x1) + half + 1,
          std::max(y0, y1) + half + 1, color, alpha, [&](double px, double py) {
              // Distance from the pixel centre to the segment; coverage falls off over 1 px.
              double t = length_sq > 0 ? ((px - x0) * dx + (py - y0) * dy) / length_sq : 0.0;
              t = std::clamp(t, 0.0, 1.0);
              double ex = px - (x0 + t * dx);
              double ey = py - (y0 + t * dy);
              return half + 0.5 - std::sqrt(ex * ex + ey * ey);
          });
}

void Canvas::disc(double cx, double cy, double radius, Color color, double alpha) {
    shade(cx - radius - 1, cy - radius - 1, cx + radius + 1, cy + radius + 1, color, alpha,
          [&](double px, double py) { return radius + 0.5 - std::hypot(px - cx, py - cy); });
}

void Canvas::ring(double cx, double cy, double radius, double width, Color color, double alpha) {
    double half = width / 2;
    shade(cx - radius - half - 1, cy - radius - half - 1, cx + radius + half + 1,
          cy + radius + half + 1, color, alpha, [&](double px, double py) {
              return half + 0.5 - std::abs(std::hypot(px - cx, py - cy) - radius);
          });
}

void Canvas::fill_rect(int x, int y, int w, int h, Color color, double alpha) {
    for (int j = std::max(y, 0); j < std::min(y + h, height_); ++j) {
        for (int i = std::max(x, 0); i < std::min(x + w, width_); ++i) blend(i, j, color, alpha);
    }
}

void Canvas::stroke_rect(int x, int y, int w, int h, int width, Color color) {
    fill_rect(x, y, w, width, color);
    fill_rect(x, y + h - width, w, width, color);
    fill_rect(x, y, width, h, color);
    fill_rect(x + w - width, y, width, h, color);
}

int Canvas::text(int x, int y, std::string_view s, int scale, Color color) {
    int pen = x;
    for (char c : s) {
        const auto& rows = glyph(c);
        for (int row = 0; row < kGlyphHeight; ++row) {
            for (int col = 0; col < kGlyphWidth; ++col) {
                if ((rows[static_cast<size_t>(row)] >> (kGlyphWidth - 1 - col)) & 1) {
                    fill_rect(pen + col * scale, y + row * scale, scale, scale, color);
                }
            }
        }
        pen += kGlyphAdvance * scale;
    }
    return pen - x;
}

int Canvas::text_width(std::string_view s, int scale) {
    if (s.empty()) return 0;
    return (static_cast<int>(s.size()) * kGlyphAdvance - (kGlyphAdvance - kGlyphWidth)) * scale;
}

int Canvas::text_height(int scale) { return kGlyphHeight * scale; }

namespace {

struct PngSink {
    std::string bytes;
    std::string error;
};

void append_bytes(png_structp png, png_bytep data, png_size_t length) {
    auto* sink = static_cast<PngSink*>(png_get_io_ptr(png));
    sink->bytes.append(reinterpret_cast<const char*>(data), length);
}

void flush_nothing(png_structp) {}

void on_png_error(png_structp png, png_const_charp message) {
    auto* sink = static_cast<PngSink*>(png_get_error_ptr(png));
    sink->error = message;
    png_longjmp(png, 1);
}

void on_png_warning(png_structp, png_const_charp) {}

// Runs libpng (which reports errors by longjmp) with no C++ objects that need destructors
// between setjmp and the calls that may jump.
bool run_libpng(const Canvas& canvas, const std::vector<png_bytep>& rows, PngSink* sink) {
    png_structp png =
        png_create_write_struct(PNG_LIBPNG_VER_STRING, sink, on_png_error, on_png_warning);
    if (png == nullptr) {
        sink->error = "png_create_write_struct failed";
        return false;
    }
    png_infop info = png_create_info_struct(png);
    if (info == nullptr) {
        png_destroy_write_struct(&png, nullptr);
        sink->error = "png_create_info_struct failed";
        return false;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return false;
    }
    png_set_write_fn(png, sink, append_bytes, flush_nothing);
    png_set_IHDR(png, info, static_cast<png_uint_32>(canvas.width()),
                 static_cast<png_uint_32>(canvas.height()), /*bit_depth=*/8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    png_write_image(png, const_cast<png_bytepp>(rows.data()));
    png_write_end(png, nullptr);
    png_destroy_write_struct(&png, &info);
    return true;
}

}  // namespace

Result<std::string> encode_png(const Canvas& canvas) {
    std::vector<png_bytep> rows(static_cast<size_t>(canvas.height()));
    const size_t stride = static_cast<size_t>(canvas.width()) * 3;
    for (size_t j = 0; j < rows.size(); ++j) {
        // libpng only reads the rows; its API takes them as non-const.
        rows[j] = const_cast<png_bytep>(canvas.rgb().data() + j * stride);
    }
    PngSink sink;
    if (!run_libpng(canvas, rows, &sink)) {
        return Status::internal("PNG encoding failed: " + sink.error);
    }
    return std::move(sink.bytes);
}

Status write_png(const std::filesystem::path& path, const Canvas& canvas) {
    SB_ASSIGN_OR_RETURN(std::string bytes, encode_png(canvas));
    Status written = util::write_file_atomic(path, bytes);
    if (!written.ok()) {
        return written.with_prefix(path.string() +
                                   ": cannot write the PNG (is the directory there "
                                   "and writable?)");
    }
    return {};
}

}  // namespace sb::render
