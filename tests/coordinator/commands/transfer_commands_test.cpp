// `coordinator transfer` in process (run_transfer), and the one definition of the transfer
// options' flags (transfer_flags.h) that it, `transfer --batch` and `evaluate` share.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "common/diffusion/transfer.h"
#include "common/motion/bvh.h"
#include "common/net/identity.h"
#include "common/util/cli.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/commands/commands.h"
#include "coordinator/commands/transfer_command.h"
#include "coordinator/commands/transfer_flags.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "coordinator/store/withdrawals.h"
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

namespace {

unsigned mode_of(const fs::path& path) {
    struct stat st {};
    REQUIRE(::stat(path.c_str(), &st) == 0);
    return st.st_mode & 0777;
}

// A coordinator store (init_store: allowlist, audit log) with models as `serve` files them:
// happy v1, v2 by clinic-a, tired v1, v2 by clinic-b, each with its entry.json.
struct CoordinatorStore {
    test::TempDir dir{"sbrule"};
    fs::path store = dir / "store";
    fs::path input = dir / "input" / "happy_000.bvh";

    CoordinatorStore() {
        REQUIRE(init_store(store).ok());
        for (const char* site : {"clinic-a", "clinic-b"}) {
            auto identity = net::generate_identity();
            REQUIRE(identity.ok());
            REQUIRE(
                add_site(StorePaths{store}.sites(), site, Role::kSite, identity->public_identity)
                    .ok());
        }
        test::write_synth_walks(dir / "train_happy", "happy", 2, 1);
        test::write_synth_walks(dir / "train_tired", "tired", 2, 1);
        for (int version : {1, 2}) {
            add("happy", version, "clinic-a", dir / "train_happy", 10 + version);
            add("tired", version, "clinic-b", dir / "train_tired", 20 + version);
        }
        test::write_synth_walks(dir / "input", "happy", 1, 7, 40, 30);
    }

    void add(const std::string& style, int version, const std::string& site, const fs::path& data,
             uint64_t seed) {
        const fs::path model = test::add_store_model(store, style, version, data, seed);
        RegistryEntry entry;
        entry.style = style;
        entry.version = version;
        entry.site = site;
        entry.manifest_sha256 = util::sha256_file_hex(model / "manifest.json").value();
        entry.weights_sha256 = util::sha256_file_hex(model / "weights.safetensors").value();
        entry.weights_bytes = static_cast<int64_t>(fs::file_size(model / "weights.safetensors"));
        entry.published_at = version;
        entry.accepted_at = "2025-01-01T00:00:00Z";
        entry.upload = "u" + std::to_string(version);
        REQUIRE(util::write_file_atomic(model / "entry.json", entry_to_json(entry)).ok());
    }

    TransferCommandOptions options(const std::string& out) const {
        TransferCommandOptions o;
        o.store = store.string();
        o.from_style = "happy";
        o.to_style = "tired";
        o.motion_path = input.string();
        o.out_path = (dir / out).string();
        o.options.steps = 2;
        return o;
    }
};

}  // namespace

TEST_CASE(
    "coordinator transfer in process: withdrawn versions and revoked sites' models are not "
    "used, as serve refuses them",
    "[coordinator][withdrawal]") {
    CoordinatorStore s;
    const StorePaths paths{s.store};
    const TransferReport latest = run_transfer(s.options("latest.bvh")).value();
    CHECK(latest.from_version == 2);
    CHECK(latest.to_version == 2);

    // The latest happy withdrawn: "latest" is the one before it; asked for, it is refused.
    REQUIRE(withdraw_model(paths, "happy", 2, "trained on the wrong files").ok());
    const TransferReport fallback = run_transfer(s.options("fallback.bvh")).value();
    CHECK(fallback.from_version == 1);
    auto pinned = s.options("never.bvh");
    pinned.from_version = 2;
    const auto refused = run_transfer(pinned);
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kNotFound);
    CHECK_THAT(refused.status().message(),
               Catch::Contains("model happy/2 is withdrawn by the operator at") &&
                   Catch::Contains("trained on the wrong files"));

    // clinic-b revoked: none of its versions is used.
    REQUIRE(revoke_site(paths.sites(), "clinic-b").ok());
    const auto revoked = run_transfer(s.options("never.bvh"));
    REQUIRE_FALSE(revoked.ok());
    CHECK_THAT(revoked.status().message(),
               Catch::Contains("no version of style 'tired'") &&
                   Catch::Contains("v2: withdrawn: its site 'clinic-b' was revoked at") &&
                   Catch::Contains("v1: withdrawn: its site 'clinic-b' was revoked at"));
    CHECK_FALSE(fs::exists(s.dir / "never.bvh"));
}

TEST_CASE(
    "coordinator transfer in process: a motion over the reader's bounds or on another rig "
    "is refused from its header, before any weights load",
    "[coordinator][bounds]") {
    CoordinatorStore s;
    // The memory bomb of issue 26, generated here (1.4 MB).
    const fs::path bomb = s.dir / "bomb.bvh";
    REQUIRE(util::write_file_atomic(bomb, test::bvh_memory_bomb()).ok());
    // A model's weights gone: a refusal from the header comes before they would be read.
    fs::remove(s.store / "models" / "happy" / "2" / "weights.safetensors");

    auto local = s.options("never.bvh");
    local.motion_path = bomb.string();
    const auto refused = run_transfer(local);
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(refused.status().message(),
               Catch::StartsWith(bomb.string() + ":") &&
                   Catch::Contains("more than 512 joints, the reader's limit max_joints"));

    // A motion on another rig: named against the source model.
    auto other_rig = s.options("never.bvh");
    other_rig.motion_path = (test::data_dir() / "bvh" / "real_like" / "cmu_cgspeed.bvh").string();
    const auto rig = run_transfer(other_rig);
    REQUIRE_FALSE(rig.ok());
    CHECK_THAT(rig.status().message(),
               Catch::Contains("the motion has 31 joints, model 'happy' v2"));

    // The client checks the same bounds before it reads the file or connects (nothing listens
    // on port 1): the bomb, then its shape within max_joints, refused on its 'Frames:'.
    test::TempDir keys{"sbkeys"};
    auto client = net::generate_identity();
    auto coordinator = net::generate_identity();
    REQUIRE(client.ok());
    REQUIRE(coordinator.ok());
    REQUIRE(net::write_identity(keys.path(), "site", *client).ok());
    REQUIRE(net::write_identity(keys.path(), "coordinator", *coordinator).ok());
    auto remote = s.options("never.bvh");
    remote.store.clear();
    remote.connect = "tcp://127.0.0.1:1";
    remote.key = (keys / "site.key").string();
    remote.coordinator_key = (keys / "coordinator.pub").string();
    remote.timeout_s = 1;
    remote.motion_path = bomb.string();
    const auto sent = run_transfer(remote);
    REQUIRE_FALSE(sent.ok());
    CHECK(sent.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(sent.status().message(),
               Catch::Contains("more than 512 joints, the reader's limit max_joints"));
    REQUIRE(util::write_file_atomic(bomb, test::bvh_memory_bomb(/*joints=*/400)).ok());
    CHECK_THAT(run_transfer(remote).status().message(),
               Catch::Contains("'Frames: 600000' is more than 216000 frames, the reader's limit "
                               "max_frame_lines"));
    CHECK_FALSE(fs::exists(s.dir / "never.bvh"));
}

TEST_CASE("coordinator transfer in process: the restyled motion is its owner's under umask 022",
          "[coordinator][files]") {
    CoordinatorStore s;
    const mode_t old_mask = ::umask(022);
    const auto report = run_transfer(s.options("out.bvh"));
    ::umask(old_mask);
    REQUIRE(report.ok());
    CHECK(mode_of(s.dir / "out.bvh") == 0600);
}
