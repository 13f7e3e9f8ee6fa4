#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "common/motion/bvh.h"
#include "common/motion/motion.h"
#include "examples/synth_motion/gait.h"
#include "examples/synth_motion/style_stats.h"
#include "examples/synth_motion/styles.h"
#include "tests/test_support.h"

namespace {

using sb::synth::StyleStats;

std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

sb::test::ProcessResult synth(std::vector<std::string> args) {
    args.insert(args.begin(), sb::test::executable("synth_motion").string());
    return sb::test::run_process(args);
}

sb::synth::Walk walk(const std::string& style, uint64_t seed, int clip, double fps = 30,
                     int frames = 0) {
    sb::synth::WalkOptions o;
    o.style = style;
    o.seed = seed;
    o.clip_index = clip;
    o.fps = fps;
    o.frames = frames;
    auto w = sb::synth::generate_walk(o);
    REQUIRE(w.ok());
    return std::move(w).value();
}

// Style statistics of `clips` clips of a style, and their mean.
std::vector<StyleStats> stats_of(const std::string& style, uint64_t seed, int clips) {
    std::vector<StyleStats> out;
    for (int i = 0; i < clips; ++i) {
        auto s = sb::synth::compute_style_stats(walk(style, seed, i).motion);
        REQUIRE(s.ok());
        out.push_back(*s);
    }
    return out;
}

std::vector<double> as_vector(const StyleStats& s) {
    return {
        s.speed,         s.cadence,      s.knee_flexion, s.knee_peak,         s.arm_swing,
        s.elbow_flexion, s.bounce * 100, s.trunk_lean,   s.head_height * 100, s.foot_lift * 100};
}

}  // namespace

TEST_CASE("synth_motion: the same seed writes the same bytes, another seed another walk",
          "[synth]") {
    sb::test::TempDir dir;
    for (const char* sub : {"a", "b", "c"}) {
        std::string seed = std::string(sub) == "c" ? "8" : "7";
        auto r = synth({"--out", (dir / sub).string(), "--style", "proud", "--clips", "2", "--seed",
                        seed, "--frames", "120"});
        REQUIRE(r.exit_code == 0);
    }
    for (const char* name : {"proud_000.bvh", "proud_001.bvh"}) {
        std::string a = slurp(dir / "a" / name);
        REQUIRE(a.size() > 10000);
        CHECK(a == slurp(dir / "b" / name));
        CHECK(a != slurp(dir / "c" / name));
    }
    CHECK(slurp(dir / "a" / "proud_000.bvh") != slurp(dir / "a" / "proud_001.bvh"));
}

TEST_CASE("synth_motion: files read back as a centimetre humanoid long enough for many clips",
          "[synth]") {
    sb::test::TempDir dir;
    auto r = synth({"--out", dir.path().string(), "--style", "neutral", "--clips", "2"});
    REQUIRE(r.exit_code == 0);
    for (const char* name : {"neutral_000.bvh", "neutral_001.bvh"}) {
        auto m = sb::motion::read_bvh(dir / name);
        REQUIRE(m.ok());
        CHECK(m->fps == Approx(30));
        CHECK(m->joints() == 22);
        CHECK(m->skeleton.file_unit_in_metres == Approx(0.01));
        CHECK(m->skeleton.joints[0].name == "Hips");
        CHECK(m->skeleton.joints[0].channels.size() == 6);
        for (const char* joint : {"Spine2", "Neck", "Head", "LeftArm", "RightHand", "LeftUpLeg",
                                  "LeftLeg", "LeftFoot", "LeftToeBase", "RightToeBase"}) {
            CHECK(m->skeleton.find(joint) >= 0);
        }
        // 10-15 s at 30 fps: at least 20 clips of 150 frames with stride 8.
        CHECK(m->duration_s() >= 10.0 - 1e-9);
        CHECK(m->duration_s() <= 15.0 + 1e-9);
        CHECK((m->frames() - 150) / 8 + 1 >= 20);
        // Read in metres: the pelvis of a standing-height adult, the feet on the floor.
        auto world = sb::motion::forward_kinematics(*m);
        double lowest = 1e9;
        for (const auto& p : world) lowest = std::min(lowest, p.y);
        CHECK(lowest == Approx(0.02).margin(0.01));
        for (const auto& root : m->root_position) {
            REQUIRE(root.y > 0.8);
            REQUIRE(root.y < 1.0);
        }
    }
}

TEST_CASE("synth: paths vary in speed and turning, so the condition signal varies", "[synth]") {
    // Over a handful of clips: straight stretches, curves both ways, and speed changes.
    double max_left = 0, max_right = 0, min_speed = 1e9, max_speed = 0;
    int straight_frames = 0, total = 0;
    for (int clip = 0; clip < 6; ++clip) {
        sb::motion::Motion m = walk("neutral", 3, clip).motion;
        const int second = 30;
        for (int f = second; f + second < m.frames(); f += 5) {
            // Travel direction over +-0.5 s from the root path; yaw rate from its change.
            auto dir = [&](int a, int b) {
                auto d = m.root_position[static_cast<size_t>(b)] -
                         m.root_position[static_cast<size_t>(a)];
                return std::atan2(d.x, d.z);
            };
            double before = dir(f - 15, f), after = dir(f, f + 15);
            double yaw_rate = sb::motion::wrap_angle(after - before) / 0.5;
            max_left = std::max(max_left, yaw_rate);
            max_right = std::min(max_right, yaw_rate);
            auto d = m.root_position[static_cast<size_t>(f + 15)] -
                     m.root_position[static_cast<size_t>(f - 15)];
            double speed = std::hypot(d.x, d.z);
            min_speed = std::min(min_speed, speed);
            max_speed = std::max(max_speed, speed);
            straight_frames += std::abs(yaw_rate) < sb::motion::radians(5) ? 1 : 0;
            ++total;
        }
    }
    CHECK(max_left > sb::motion::radians(40));    // a sharp left turn somewhere
    CHECK(max_right < -sb::motion::radians(40));  // and a sharp right one
    CHECK(max_speed > 1.5 * min_speed);           // speeding up and slowing down
    CHECK(straight_frames > total / 10);          // and walking straight
}

TEST_CASE("synth: styles differ by what they claim, with margins", "[synth]") {
    std::map<std::string, StyleStats> mean;
    for (const auto& style : sb::synth::styles()) {
        mean[style.name] = sb::synth::mean_stats(stats_of(style.name, 1, 3));
    }
    const StyleStats& neutral = mean["neutral"];
    // sneaky: crouched (bent knees, low head), leaning forward, hands held up in front.
    CHECK(mean["sneaky"].knee_flexion > neutral.knee_flexion + 30);
    CHECK(mean["sneaky"].head_height < neutral.head_height - 0.12);
    CHECK(mean["sneaky"].trunk_lean > 18);
    CHECK(mean["sneaky"].elbow_flexion > neutral.elbow_flexion + 35);
    // proud: upright or leaning back, long strides, wide arm swing.
    CHECK(mean["proud"].trunk_lean < -2);
    CHECK(mean["proud"].arm_swing > neutral.arm_swing + 8);
    CHECK(mean["proud"].step_length > neutral.step_length + 0.03);
    // tired: slow cadence, little arm swing, stooped, feet barely lifted, little bounce.
    CHECK(mean["tired"].cadence < neutral.cadence - 15);
    CHECK(mean["tired"].arm_swing < neutral.arm_swing - 10);
    CHECK(mean["tired"].trunk_lean > neutral.trunk_lean + 4);
    CHECK(mean["tired"].foot_lift < neutral.foot_lift - 0.05);
    CHECK(mean["tired"].bounce < neutral.bounce - 0.02);
    // happy: quick steps, big swing with bent elbows, more bounce.
    CHECK(mean["happy"].cadence > neutral.cadence + 15);
    CHECK(mean["happy"].arm_swing > neutral.arm_swing + 12);
    CHECK(mean["happy"].bounce > neutral.bounce + 0.015);
    // stiff: knees barely bend in swing, arms hang still, no elbow bend.
    CHECK(mean["stiff"].knee_peak < neutral.knee_peak - 20);
    CHECK(mean["stiff"].arm_swing < 8);
    CHECK(mean["stiff"].elbow_flexion < 8);
}

TEST_CASE("synth: every clip of another seed is closest to its own style's centroid", "[synth]") {
    // Centroids from seed 1, clips from seed 2, distances in units of the within-style spread:
    // the styles are distributions that do not overlap.
    std::map<std::string, std::vector<double>> centroid;
    std::map<std::string, std::vector<std::vector<double>>> members;
    for (const auto& style : sb::synth::styles()) {
        auto list = stats_of(style.name, 1, 4);
        centroid[style.name] = as_vector(sb::synth::mean_stats(list));
        for (const auto& s : list) members[style.name].push_back(as_vector(s));
    }
    const size_t dims = centroid.begin()->second.size();
    std::vector<double> spread(dims, 0);
    size_t count = 0;
    for (const auto& [name, list] : members) {
        for (const auto& v : list) {
            for (size_t d = 0; d < dims; ++d) spread[d] += std::pow(v[d] - centroid[name][d], 2);
            ++count;
        }
    }
    for (double& s : spread) s = std::sqrt(s / static_cast<double>(count)) + 1e-9;
    for (const auto& style : sb::synth::styles()) {
        for (const auto& s : stats_of(style.name, 2, 2)) {
            std::vector<double> v = as_vector(s);
            std::string best;
            double best_distance = 1e300;
            for (const auto& [name, c] : centroid) {
                double dist = 0;
                for (size_t d = 0; d < dims; ++d) dist += std::pow((v[d] - c[d]) / spread[d], 2);
                if (dist < best_distance) {
                    best_distance = dist;
                    best = name;
                }
            }
            CHECK(best == style.name);
        }
    }
}

TEST_CASE("synth: clips of one style vary (a distribution, not one motion)", "[synth]") {
    auto list = stats_of("neutral", 1, 4);
    double lo = 1e9, hi = -1e9;
    for (const auto& s : list) {
        lo = std::min(lo, s.arm_swing);
        hi = std::max(hi, s.arm_swing);
    }
    CHECK(hi - lo > 0.5);  // degrees of arm swing between clips
}

TEST_CASE("synth: stance feet stay planted", "[synth]") {
    for (const auto& style : sb::synth::styles()) {
        sb::motion::Motion m = walk(style.name, 5, 0).motion;
        auto stats = sb::synth::compute_style_stats(m);
        REQUIRE(stats.ok());
        INFO(style.name << " foot sliding " << stats->foot_sliding * 100 << " cm/s");
        // Rolling over heel and ball included: a few cm/s (walking is ~100 cm/s).
        CHECK(stats->foot_sliding < 0.08);
        // A ball of the foot flat on the floor (within 3 mm) does not move: under 1 cm/s
        // (measured 0.1-0.35 cm/s; what remains is rolling onto and off the ball).
        auto world = sb::motion::forward_kinematics(m);
        const int joints = m.joints();
        for (const char* toe : {"LeftToeBase", "RightToeBase"}) {
            int j = m.skeleton.find(toe);
            double floor = 1e9;
            for (int f = 0; f < m.frames(); ++f) {
                floor = std::min(floor, world[static_cast<size_t>(f * joints + j)].y);
            }
            double speed = 0;
            int pairs = 0;
            for (int f = 0; f + 1 < m.frames(); ++f) {
                const auto& a = world[static_cast<size_t>(f * joints + j)];
                const auto& b = world[static_cast<size_t>((f + 1) * joints + j)];
                if (a.y > floor + 0.003 || b.y > floor + 0.003) continue;
                speed += std::hypot(b.x - a.x, b.z - a.z) * m.fps;
                ++pairs;
            }
            REQUIRE(pairs > m.frames() / 3);  // planted for a good part of the walk
            CHECK(speed / pairs < 0.01);
        }
    }
}

TEST_CASE("synth_motion: --fps 120 is the same motion sampled four times as often", "[synth]") {
    sb::test::TempDir dir;
    REQUIRE(
        synth({"--out", (dir / "30").string(), "--style", "happy", "--seed", "4", "--frames", "91"})
            .exit_code == 0);
    REQUIRE(synth({"--out", (dir / "120").string(), "--style", "happy", "--seed", "4", "--fps",
                   "120", "--frames", "361"})
                .exit_code == 0);
    auto slow = sb::motion::read_bvh(dir / "30" / "happy_000.bvh");
    auto fast = sb::motion::read_bvh(dir / "120" / "happy_000.bvh");
    REQUIRE(slow.ok());
    REQUIRE(fast.ok());
    CHECK(fast->fps == Approx(120));
    REQUIRE(fast->frames() == 361);
    auto a = sb::motion::forward_kinematics(*slow);
    auto b = sb::motion::forward_kinematics(*fast);
    const size_t joints = static_cast<size_t>(slow->joints());
    double worst = 0;
    for (size_t f = 0; f < static_cast<size_t>(slow->frames()); ++f) {
        for (size_t j = 0; j < joints; ++j) {
            worst = std::max(worst, sb::motion::norm(a[f * joints + j] - b[4 * f * joints + j]));
        }
    }
    CHECK(worst < 1e-4);  // metres
}

TEST_CASE("synth_motion: bad arguments exit 2 with a message that names the problem", "[synth]") {
    sb::test::TempDir dir;
    std::string out = dir.path().string();
    struct Case {
        std::vector<std::string> args;
        std::string message;
    };
    // (Each run costs a process start; number parsing as such is tested with the CLI helper.)
    std::vector<Case> cases = {
        {{"--out", out, "--style", "grumpy"}, "unknown style 'grumpy' (known: neutral, proud"},
        {{"--style", "proud"}, "missing required option --out"},
        {{"--out", out, "--style", "proud", "--clips", "0"}, "--clips: 0 is outside"},
        {{"--out", out, "--style", "proud", "--fps", "0"}, "--fps: 0 is outside"},
    };
    for (const Case& c : cases) {
        auto r = synth(c.args);
        INFO(r.err);
        CHECK(r.exit_code == 2);
        CHECK(r.err.find(c.message) != std::string::npos);
    }
    CHECK(std::filesystem::is_empty(dir.path()));  // nothing written
}

TEST_CASE("synth_motion: an output path that is a file fails with exit 1", "[synth]") {
    sb::test::TempDir dir;
    std::ofstream(dir / "taken") << "x";
    auto r = synth({"--out", (dir / "taken").string(), "--style", "tired"});
    CHECK(r.exit_code == 1);
    CHECK(r.err.find("taken") != std::string::npos);
}

TEST_CASE("synth_motion: --style list names every style", "[synth]") {
    auto r = synth({"--style", "list"});
    REQUIRE(r.exit_code == 0);
    for (const auto& style : sb::synth::styles()) {
        CHECK(r.out.find(style.name) != std::string::npos);
    }
    CHECK(sb::synth::styles().size() >= 4);
}

TEST_CASE("synth_stats: prints per-file and per-style rows, or JSON", "[synth]") {
    sb::test::TempDir dir;
    REQUIRE(
        synth({"--out", dir.path().string(), "--style", "sneaky", "--clips", "2", "--frames", "90"})
            .exit_code == 0);
    std::string program = sb::test::executable("synth_stats").string();
    auto table = sb::test::run_process({program, "--data", dir.path().string()});
    REQUIRE(table.exit_code == 0);
    CHECK(table.out.find("sneaky_001.bvh") != std::string::npos);
    CHECK(table.out.find("sneaky (2)") != std::string::npos);
    auto json = sb::test::run_process({program, "--data", dir.path().string(), "--json"});
    REQUIRE(json.exit_code == 0);
    CHECK(json.out.find("\"knee_flexion_deg\"") != std::string::npos);
    auto missing = sb::test::run_process({program, "--data", (dir / "nope").string()});
    CHECK(missing.exit_code == 1);
    CHECK(missing.err.find("no such file or directory") != std::string::npos);
}

TEST_CASE("style stats: a motion without the expected joints is refused by name", "[synth]") {
    sb::motion::Motion m = walk("neutral", 1, 0, 30, 60).motion;
    m.skeleton.joints[static_cast<size_t>(m.skeleton.find("LeftLeg"))].name = "LeftKnee";
    auto s = sb::synth::compute_style_stats(m);
    REQUIRE_FALSE(s.ok());
    CHECK(s.status().message().find("'LeftLeg'") != std::string::npos);
    sb::motion::Motion short_motion = walk("neutral", 1, 0, 30, 20).motion;
    CHECK_FALSE(sb::synth::compute_style_stats(short_motion).ok());
}
