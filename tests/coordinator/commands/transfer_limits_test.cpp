// Every transfer option's range is read in three places: the command-line flag, the wire
// protocol and TransferOptions::validate. These tests hold all three to util/transfer_limits.h,
// so that a range changed there changes everywhere, and one changed anywhere else fails here.
#include "common/util/transfer_limits.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <initializer_list>
#include <map>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/diffusion/transfer.h"
#include "common/net/protocol.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/commands/transfer_flags.h"

using namespace sb;
namespace limits = sb::transfer_limits;

namespace {

// The parts joined (appended one by one: g++ 12 at -O3 warns falsely, -Wstringop-overflow, on
// chains of string `+`).
std::string cat(std::initializer_list<std::string_view> parts) {
    std::string out;
    for (std::string_view part : parts) out.append(part);
    return out;
}

// One option: its range and how to set its TransferOptions member to a value.
struct Option {
    std::string field;
    std::string flag;
    double min;
    double max;
    bool integral;
    bool on_wire;
    std::function<void(diffusion::TransferOptions&, double)> set;
};

Option option(const limits::IntRange& range, bool on_wire,
              std::function<void(diffusion::TransferOptions&, double)> set) {
    return {range.field,
            range.flag,
            static_cast<double>(range.min),
            static_cast<double>(range.max),
            true,
            on_wire,
            std::move(set)};
}
Option option(const limits::RealRange& range, bool on_wire,
              std::function<void(diffusion::TransferOptions&, double)> set) {
    return {range.field, range.flag, range.min, range.max, false, on_wire, std::move(set)};
}

std::vector<Option> all_options() {
    using O = diffusion::TransferOptions;
    return {
        option(limits::kSteps, true, [](O& o, double v) { o.steps = static_cast<int>(v); }),
        option(limits::kKeyframes, true, [](O& o, double v) { o.keyframes = v; }),
        option(limits::kMinGap, false, [](O& o, double v) { o.min_gap = static_cast<int>(v); }),
        option(limits::kAlpha, true, [](O& o, double v) { o.alpha = v; }),
        option(limits::kBlendFrames, true,
               [](O& o, double v) { o.blend_frames = static_cast<int>(v); }),
        option(limits::kKeyframeRestyle, true, [](O& o, double v) { o.keyframe_restyle = v; }),
        option(limits::kContent, true, [](O& o, double v) { o.content = v; }),
        option(limits::kRenoiseTime, true,
               [](O& o, double v) { o.renoise_time = static_cast<int64_t>(v); }),
        option(limits::kInvertTime, true,
               [](O& o, double v) { o.invert_time = static_cast<int64_t>(v); }),
        option(limits::kPathGuidance, true, [](O& o, double v) { o.path_guidance = v; }),
    };
}

std::string number_text(const Option& o, double value) {
    return o.integral ? json::dump(json::Value(static_cast<int64_t>(value)))
                      : json::dump(json::Value(value));
}

// The values just inside and just outside the range: the bounds themselves, and one step (1
// for an integer, a millionth of the range for a real number) beyond each.
double step_of(const Option& o) { return o.integral ? 1.0 : (o.max - o.min) * 1e-6; }

bool flag_accepts(const Option& o, double value) {
    diffusion::TransferOptions options;
    cli::Command command("test", "the shared transfer flags");
    coord::add_transfer_flags(command, &options, {.min_gap = true, .noise = true});
    return command.parse({o.flag, number_text(o, value)}).ok();
}

bool validate_accepts(const Option& o, double value) {
    diffusion::TransferOptions options;
    o.set(options, value);
    return options.validate().ok();
}

Status wire_status(const std::string& field, const std::string& value_text) {
    // The required fields at valid values (but the one under test), then the one under test.
    const std::pair<std::string, std::string> required[] = {
        {"steps", "8"}, {"keyframes", "5"}, {"alpha", "0.1"}, {"seed", "0"}};
    std::string header = R"({"v":1,"kind":"transfer","id":1,"from":"a","to":"b","method":"kmcg")";
    for (const auto& [key, text] : required) {
        if (key != field) header += cat({",\"", key, "\":", text});
    }
    header += cat({",\"", field, "\":", value_text, "}"});
    const std::vector<std::string> frames = {header, "HIERARCHY\n"};
    std::vector<std::string_view> views(frames.begin(), frames.end());
    auto decoded = net::decode_request(std::span<const std::string_view>(views));
    return decoded.ok() ? Status() : decoded.status();
}

}  // namespace

TEST_CASE("transfer limits: the flag, the wire and validate accept each option's same range",
          "[coordinator]") {
    for (const Option& o : all_options()) {
        INFO(o.field << " " << o.flag << " [" << o.min << ", " << o.max << "]");
        const double step = step_of(o);
        for (double inside : {o.min, o.max}) {
            INFO("inside: " << number_text(o, inside));
            CHECK(flag_accepts(o, inside));
            CHECK(validate_accepts(o, inside));
            if (o.on_wire) CHECK(wire_status(o.field, number_text(o, inside)).ok());
        }
        for (double outside : {o.min - step, o.max + step}) {
            INFO("outside: " << number_text(o, outside));
            CHECK_FALSE(flag_accepts(o, outside));
            CHECK_FALSE(validate_accepts(o, outside));
            if (o.on_wire) {
                const Status wire = wire_status(o.field, number_text(o, outside));
                CHECK_FALSE(wire.ok());
                CHECK_THAT(wire.message(), Catch::Contains(o.field));
            }
        }
    }
}

TEST_CASE("transfer limits: the defaults are inside their ranges, and validate names the field",
          "[coordinator]") {
    const diffusion::TransferOptions defaults;
    CHECK(defaults.validate().ok());
    for (const Option& o : all_options()) {
        diffusion::TransferOptions options;
        o.set(options, o.max + 2 * step_of(o));
        const Status s = options.validate();
        REQUIRE_FALSE(s.ok());
        CHECK_THAT(s.message(),
                   Catch::StartsWith(cat({o.field, " "})) && Catch::Contains("outside ["));
    }
    // Not a number is outside every real range.
    diffusion::TransferOptions nan_guidance;
    nan_guidance.path_guidance = std::nan("");
    CHECK_FALSE(nan_guidance.validate().ok());
}

TEST_CASE("transfer limits: a seed is what a JSON integer holds, on the flag, wire and validate",
          "[coordinator]") {
    auto flag = [](const std::string& text) {
        diffusion::TransferOptions options;
        cli::Command command("test", "the shared transfer flags");
        coord::add_transfer_flags(command, &options);
        return command.parse({"--seed", text}).ok();
    };
    const std::string max = std::to_string(limits::kSeed.max);
    const std::string over = "9223372036854775808";  // kSeed.max + 1
    REQUIRE(max == "9223372036854775807");
    CHECK(flag("0"));
    CHECK(flag(max));
    CHECK_FALSE(flag(over));
    CHECK_FALSE(flag("-1"));
    CHECK(wire_status("seed", max).ok());
    CHECK_FALSE(wire_status("seed", over).ok());
    CHECK_FALSE(wire_status("seed", "-1").ok());
    diffusion::TransferOptions options;
    options.seed = static_cast<uint64_t>(limits::kSeed.max);
    CHECK(options.validate().ok());
    options.seed += 1;
    CHECK_THAT(options.validate().message(), Catch::StartsWith("seed ") && Catch::Contains(max));
}

TEST_CASE("transfer limits: docs/transfer.md's option table states the code's defaults and ranges",
          "[coordinator]") {
    auto text = util::read_file(cat({SB_SOURCE_DIR, "/docs/transfer.md"}), 1 << 20);
    REQUIRE(text.ok());
    // The table's rows: "| `--flag` | default | range | meaning |".
    std::map<std::string, std::pair<std::string, std::string>> rows;
    std::istringstream lines(*text);
    for (std::string line; std::getline(lines, line);) {
        if (line.rfind("| `--", 0) != 0) continue;
        std::vector<std::string> cells;
        size_t begin = 2;
        for (size_t end; (end = line.find(" | ", begin)) != std::string::npos; begin = end + 3) {
            cells.push_back(line.substr(begin, end - begin));
        }
        REQUIRE(cells.size() >= 3);
        const std::string flag = cells[0].substr(1, cells[0].size() - 2);  // without the `s
        rows[flag] = {cells[1], cells[2]};
    }
    const diffusion::TransferOptions d;
    auto real = [](double v) { return limits::RealRange::format(v); };
    auto integer = [](int64_t v) { return std::to_string(v); };
    const std::map<std::string, std::pair<std::string, std::string>> expected = {
        {"--steps", {integer(d.steps), limits::kSteps.text()}},
        {"--keyframes", {real(d.keyframes), limits::kKeyframes.text()}},
        {"--min-gap", {integer(d.min_gap), limits::kMinGap.text()}},
        {"--alpha", {real(d.alpha), limits::kAlpha.text()}},
        {"--blend", {integer(d.blend_frames), limits::kBlendFrames.text()}},
        {"--keyframe-restyle", {real(d.keyframe_restyle), limits::kKeyframeRestyle.text()}},
        {"--content", {real(d.content), limits::kContent.text()}},
        {"--renoise", {integer(d.renoise_time), limits::kRenoiseTime.text()}},
        {"--invert-to", {integer(d.invert_time), limits::kInvertTime.text()}},
        {"--path-guidance", {real(d.path_guidance), limits::kPathGuidance.text()}},
        {"--seed", {integer(static_cast<int64_t>(d.seed)), limits::kSeed.text()}},
        {"--method",
         {cat({"`", diffusion::transfer_method_name(d.method), "`"}),
          "`vanilla`, `projection`, `kmcg`"}},
        {"--noise",
         {cat({"`", diffusion::measurement_noise_name(d.measurement_noise), "`"}),
          "`fresh`, `predicted`"}},
    };
    for (const auto& [flag, want] : expected) {
        INFO(flag);
        REQUIRE(rows.count(flag) == 1);
        CHECK(rows[flag].first == want.first);
        CHECK(rows[flag].second == want.second);
    }
    // Every flag the shared transfer flags register has its row, and the table has no others.
    diffusion::TransferOptions options;
    cli::Command command("test", "the shared transfer flags");
    coord::add_transfer_flags(command, &options, {.min_gap = true, .noise = true});
    std::istringstream help(command.help());
    size_t registered = 0;
    for (std::string line; std::getline(help, line);) {
        const size_t at = line.find("--");
        if (at == std::string::npos || line.find_first_not_of(' ') != at) continue;
        const std::string flag = line.substr(at, line.find(' ', at) - at);
        if (flag == "--help") continue;
        INFO(flag);
        CHECK(expected.count(flag) == 1);
        ++registered;
    }
    CHECK(registered == expected.size() - 1);  // --method is each command's own
    CHECK(rows.size() == expected.size());
}
