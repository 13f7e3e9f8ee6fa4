#pragma once

#include <array>
#include <cstdint>

// A 5x7 pixel bitmap font for ASCII 32..126, so the renderer can label pictures without a font
// library. Each glyph is 7 rows; bit 4 of a row is its leftmost pixel.
namespace sb::render {

constexpr int kGlyphWidth = 5;
constexpr int kGlyphHeight = 7;
constexpr int kGlyphAdvance = 6;  // pixels from one glyph to the next at scale 1

// The rows of character `c`; characters outside 32..126 get a filled box.
const std::array<uint8_t, kGlyphHeight>& glyph(char c);

}  // namespace sb::render
