#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <string>
#include <type_traits>

// The accepted range of every transfer option, in one place for everything that reads one: the
// command-line flags (coordinator/commands/transfer_flags.cpp), the wire protocol
// (net/protocol.cpp) and diffusion::TransferOptions::validate. Changing a range is one edit here;
// tests/coordinator/commands/transfer_limits_test.cpp checks that all three take the same
// numbers. In the bottom layer so that each of them can include it.
namespace sb::transfer_limits {

// A closed range [min, max] of one option.
template <typename T>
struct Range {
    const char* field;  // the TransferOptions member and the wire field ("" when not on the wire)
    const char* flag;   // the command-line flag
    T min;
    T max;

    bool contains(T value) const {
        if constexpr (std::is_floating_point_v<T>) {
            if (!std::isfinite(value)) return false;
        }
        return value >= min && value <= max;
    }
    // A value as the docs and messages write it: the shortest text that reads back the same
    // ("5", "0.01", "150").
    static std::string format(T value) {
        char buffer[32];
        const auto written = std::to_chars(buffer, buffer + sizeof buffer, value);
        return std::string(buffer, written.ptr);
    }
    // "[1, 1000]", "[0.01, 150]"
    std::string text() const {
        // Appended, not `+`: g++ 12 at -O3 warns falsely (-Wrestrict) on the chain of `+`.
        std::string out = "[";
        out += format(min);
        out += ", ";
        out += format(max);
        out += "]";
        return out;
    }
};

using IntRange = Range<int64_t>;
using RealRange = Range<double>;

inline constexpr IntRange kSteps{"steps", "--steps", 1, 1000};
// Keyframes per 150 frames: at most one per frame.
inline constexpr RealRange kKeyframes{"keyframes", "--keyframes", 0.01, 150.0};
// Frames between two keyframes: up to a whole motion (9000 frames, 300 s at 30 fps).
inline constexpr IntRange kMinGap{"min_gap", "--min-gap", 1, 9000};
inline constexpr RealRange kAlpha{"alpha", "--alpha", 0.0, 1000.0};
inline constexpr IntRange kBlendFrames{"blend_frames", "--blend", 0, 1000};
inline constexpr RealRange kKeyframeRestyle{"keyframe_restyle", "--keyframe-restyle", 0.0, 1.0};
inline constexpr RealRange kContent{"content", "--content", 0.0, 1.0};
inline constexpr IntRange kRenoiseTime{"renoise_time", "--renoise", 0, 999};
inline constexpr IntRange kInvertTime{"invert_time", "--invert-to", 1, 999};
inline constexpr RealRange kPathGuidance{"path_guidance", "--path-guidance", 0.0, 4.0};
// The projection and renoise noise's seed: what a JSON integer holds.
inline constexpr IntRange kSeed{"seed", "--seed", 0, INT64_MAX};

}  // namespace sb::transfer_limits
