// `coordinator transfer` in process (run_transfer), and the one definition of the transfer
// options' flags (transfer_flags.h) that it, `transfer --batch` and `evaluate` share.
#include <catch2/catch.hpp>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "common/diffusion/transfer.h"
#include "common/motion/bvh.h"
#include "common/util/cli.h"
#include "common/util/json.h"
#include "coordinator/commands/commands.h"
#include "coordinator/commands/transfer_command.h"
#include "coordinator/commands/transfer_flags.h"
#include "tests/coordinator/transfer/model_fixture.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;
using namespace sb::coord;

namespace {

std::string json_number(double value) { return json::dump(json::Value(value)); }

// The help line of `flag` in `help` (from the flag to the end of its line).
std::string help_line(const std::string& help, const std::string& flag) {
    const size_t at = help.find("  " + flag + " ");
    if (at == std::string::npos) return "";
    return help.substr(at, help.find('\n', at) - at);
}

// What a command prints on stdout, captured in process.
std::string stdout_of(int (*command)(const std::vector<std::string>&),
                      const std::vector<std::string>& args) {
    std::ostringstream captured;
    std::streambuf* saved = std::cout.rdbuf(captured.rdbuf());
    const int code = command(args);
    std::cout.rdbuf(saved);
    CHECK(code == 0);
    return captured.str();
}

}  // namespace

TEST_CASE("transfer flags: the help shows the defaults of TransferOptions", "[coordinator]") {
    diffusion::TransferOptions options;
    cli::Command command("test", "the shared transfer flags");
    add_transfer_flags(command, &options, {.min_gap = true, .noise = true});
    const std::string help = command.help();
    const diffusion::TransferOptions defaults;
    const std::pair<std::string, std::string> expected[] = {
        {"--steps", std::to_string(defaults.steps)},
        {"--keyframes", json_number(defaults.keyframes)},
        {"--min-gap", std::to_string(defaults.min_gap)},
        {"--alpha", json_number(defaults.alpha)},
        {"--blend", std::to_string(defaults.blend_frames)},
        {"--keyframe-restyle", json_number(defaults.keyframe_restyle)},
        {"--content", json_number(defaults.content)},
        {"--renoise", std::to_string(defaults.renoise_time)},
        {"--invert-to", std::to_string(defaults.invert_time)},
        {"--path-guidance", json_number(defaults.path_guidance)},
        {"--noise", std::string(diffusion::measurement_noise_name(defaults.measurement_noise))},
        {"--seed", std::to_string(defaults.seed)},
    };
    for (const auto& [flag, value] : expected) {
        INFO(help);
        CHECK_THAT(help_line(help, flag), Catch::EndsWith("(default " + value + ")"));
    }
}

TEST_CASE("transfer flags: given flags set their fields, the others keep the defaults",
          "[coordinator]") {
    diffusion::TransferOptions options;
    cli::Command command("test", "the shared transfer flags");
    add_transfer_flags(command, &options, {.noise = true});
    REQUIRE(
        command.parse({"--steps", "7", "--alpha=0.3", "--noise", "predicted", "--seed", "9"}).ok());
    CHECK(options.steps == 7);
    CHECK(options.alpha == 0.3);
    CHECK(options.measurement_noise == diffusion::MeasurementNoise::kPredicted);
    CHECK(options.seed == 9);
    const diffusion::TransferOptions defaults;
    CHECK(options.keyframes == defaults.keyframes);
    CHECK(options.renoise_time == defaults.renoise_time);
    CHECK(options.invert_time == defaults.invert_time);
    CHECK(options.keyframe_restyle == defaults.keyframe_restyle);
    CHECK(options.content == defaults.content);
    // Ranges and parsing are the flags' own: a usage error names the flag.
    CHECK_THAT(command.parse({"--steps", "0"}).message(), Catch::Contains("--steps"));
    CHECK_FALSE(command.parse({"--noise", "loud"}).ok());
    // Without the choice there is no --min-gap.
    CHECK_FALSE(command.parse({"--min-gap", "3"}).ok());
}

TEST_CASE("transfer flags: coordinator transfer and transfer --batch print the same flag lines",
          "[coordinator]") {
    diffusion::TransferOptions options;
    cli::Command shared("test", "the shared transfer flags");
    add_transfer_flags(shared, &options);
    const std::string reference = shared.help();
    const std::string single = stdout_of(transfer_command, {"--help"});
    const std::string batch = stdout_of(transfer_command, {"--batch", "m.csv", "--help"});
    for (const char* flag :
         {"--steps", "--keyframes", "--alpha", "--blend", "--keyframe-restyle", "--content",
          "--renoise", "--invert-to", "--path-guidance", "--seed"}) {
        INFO(flag);
        REQUIRE_FALSE(help_line(reference, flag).empty());
        CHECK(help_line(single, flag) == help_line(reference, flag));
        CHECK(help_line(batch, flag) == help_line(reference, flag));
    }
}

TEST_CASE("coordinator transfer in process: the report says what was written", "[coordinator]") {
    test::TempDir dir{"sbtransfer"};
    const fs::path store = dir / "store";
    test::write_synth_walks(dir / "train_happy", "happy", 2, 1);
    test::write_synth_walks(dir / "train_tired", "tired", 2, 1);
    test::add_store_model(store, "happy", 1, dir / "train_happy", 1);
    test::add_store_model(store, "tired", 1, dir / "train_tired", 2);
    test::add_store_model(store, "tired", 3, dir / "train_tired", 3);
    test::write_synth_walks(dir / "input", "happy", 1, 7, 100, 60);  // 100 frames at 60 fps

    TransferCommandOptions options;
    options.store = store.string();
    options.from_style = "happy";
    options.to_style = "tired";
    options.motion_path = (dir / "input" / "happy_000.bvh").string();
    options.out_path = (dir / "out.bvh").string();
    options.options.steps = 3;
    const TransferReport report = run_transfer(options).value();
    CHECK(report.to_version == 3);  // the latest
    CHECK(report.method == "kmcg");
    CHECK(report.frames_in == 100);
    CHECK(report.fps_in == Approx(60.0));
    const motion::Motion output = motion::read_bvh(options.out_path).value();
    CHECK(report.frames_out == output.frames());
    CHECK(output.frames() == 50);  // 99/60 s at 30 fps: as long as the input
    const json::Value printed = [&] {
        std::ostringstream out;
        print(report, /*json=*/true, out);
        return json::parse(out.str()).value();
    }();
    CHECK(printed.find("to")->find("version")->as_int() == 3);
    CHECK(printed.find("steps")->as_int() == 3);
    CHECK(printed.find("output")->as_string() == options.out_path);

    // The command's usage checks apply to the call too; nothing is written.
    options.connect = "tcp://127.0.0.1:1";
    options.out_path = (dir / "never.bvh").string();
    const auto both = run_transfer(options);
    REQUIRE_FALSE(both.ok());
    CHECK_THAT(both.status().message(), Catch::Contains("exclude each other"));
    options.connect.clear();
    options.to_style = "../tired";
    CHECK(run_transfer(options).status().code() == StatusCode::kInvalidArgument);
    CHECK_FALSE(fs::exists(dir / "never.bvh"));
}
