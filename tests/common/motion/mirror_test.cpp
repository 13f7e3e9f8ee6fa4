// Left-right mirror images (training augmentation): the image's joints sit where their partners'
// reflections are, on rigs whose joint frames are not the world's, and mirroring twice gives the
// motion back.
#include "common/motion/mirror.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_skip.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

// Largest distance between the image's joint positions and the reflected partners' (metres).
double mirror_position_error(const Motion& original, const Motion& image, const MirrorMap& map) {
    const auto a = forward_kinematics(original);
    const auto b = forward_kinematics(image);
    const size_t joints = static_cast<size_t>(original.joints());
    double worst = 0;
    for (int t = 0; t < original.frames(); ++t) {
        for (size_t j = 0; j < joints; ++j) {
            Vec3 expected =
                a[static_cast<size_t>(t) * joints + static_cast<size_t>(map.partner[j])];
            expected.x = -expected.x;
            worst = std::max(worst, norm(b[static_cast<size_t>(t) * joints + j] - expected));
        }
    }
    return worst;
}

// Largest over non-root joints of the mean angle, over frames, between the two motions' local
// rotations of that joint (radians). The root is left out: mirroring turns a walk's heading from
// theta to -theta, which changes the root's rotation by up to a half turn on a curved walk.
double worst_mean_rotation_change(const Motion& a, const Motion& b) {
    const size_t joints = static_cast<size_t>(a.joints());
    double worst = 0;
    for (size_t j = 1; j < joints; ++j) {
        double sum = 0;
        for (int t = 0; t < a.frames(); ++t)
            sum += angle_between(a.rotation(t, static_cast<int>(j)),
                                 b.rotation(t, static_cast<int>(j)));
        worst = std::max(worst, sum / a.frames());
    }
    return worst;
}

// Largest rotation angle between two motions' local rotations (radians).
double rotation_difference(const Motion& a, const Motion& b) {
    double worst = 0;
    for (size_t i = 0; i < a.local_rotation.size(); ++i)
        worst = std::max(worst, angle_between(a.local_rotation[i], b.local_rotation[i]));
    return worst;
}

}  // namespace

TEST_CASE("mirror: side names swap in the spellings rigs use", "[motion][mirror]") {
    CHECK(other_side_name("LeftUpLeg") == "RightUpLeg");
    CHECK(other_side_name("RightHand") == "LeftHand");
    CHECK(other_side_name("mixamorig:LeftFoot") == "mixamorig:RightFoot");
    CHECK(other_side_name("Foot_L") == "Foot_R");
    CHECK(other_side_name("UpperArm_R") == "UpperArm_L");
    CHECK(other_side_name("hand.l") == "hand.r");
    CHECK(other_side_name("l_hip") == "r_hip");
    CHECK(other_side_name("lShldr") == "rShldr");
    CHECK(other_side_name("RThigh") == "LThigh");
    CHECK(other_side_name("Hips") == "Hips");
    CHECK(other_side_name("Root") == "Root");
    CHECK(other_side_name("LowerBack") == "LowerBack");
    CHECK(other_side_name("Spine1") == "Spine1");
}

TEST_CASE("mirror: the image's joints are the reflections of their partners'", "[motion][mirror]") {
    sb::test::WalkOptions options;
    options.frames = 90;
    const Motion walk = sb::test::procedural_walk(options);
    auto map = make_mirror_map(walk);
    REQUIRE(map.ok());
    CHECK(map->pairs > 0);
    const int left_foot = walk.skeleton.find("LeftFoot");
    REQUIRE(left_foot >= 0);
    CHECK(map->partner[static_cast<size_t>(left_foot)] == walk.skeleton.find("RightFoot"));
    CHECK(map->partner[0] == 0);

    auto image = mirror_motion(walk, *map);
    REQUIRE(image.ok());
    REQUIRE(image->validate().ok());
    CHECK(image->skeleton == walk.skeleton);
    CHECK(map->misfit_m < 1e-12);
    CHECK(mirror_position_error(walk, *image, *map) < 1e-9);
    // Not the motion itself: the walk curves, so its image curves the other way.
    CHECK(std::abs(image->root_position.back().x + walk.root_position.back().x) < 1e-12);
    CHECK(std::abs(walk.root_position.back().x) > 0.05);

    auto twice = mirror_motion(*image, *map);
    REQUIRE(twice.ok());
    CHECK(rotation_difference(*twice, walk) < 1e-9);
    for (size_t t = 0; t < walk.root_position.size(); ++t)
        CHECK(norm(twice->root_position[t] - walk.root_position[t]) < 1e-12);
}

TEST_CASE("mirror: rigs of real tools mirror, joint frames and all", "[motion][mirror]") {
    // Bandai-Namco's joint frames put the legs' lateral axis on local Y and the arms' on local Z;
    // LAFAN1, Mixamo and CMU use other conventions. Positions must still land on the reflections.
    for (const char* file : {"bandai_namco.bvh", "lafan1.bvh", "mixamo.bvh", "cmu_cgspeed.bvh"}) {
        INFO(file);
        auto motion = read_bvh(sb::test::data_dir() / "bvh" / "real_like" / file);
        REQUIRE(motion.ok());
        auto map = make_mirror_map(*motion);
        INFO(map.status().message());
        REQUIRE(map.ok());
        auto image = mirror_motion(*motion, *map);
        REQUIRE(image.ok());
        REQUIRE(image->validate().ok());
        // Real rigs are symmetric to a few mm (CMU's neck leans 6 mm to one side): each image
        // joint is within the accepted offset misfit of its partner's reflection.
        CHECK(map->misfit_m < 0.05);
        CHECK(mirror_position_error(*motion, *image, *map) <= map->misfit_m + 1e-6);
        // The image turns each joint the way the rig turns it in real takes: a reflection that
        // only fits the bones would twist a limb half a turn about itself (mean change ~180
        // degrees; the right one stays under 46 on these walks, under 76 on the real takes with
        // the widest arm swing, where left and right are half a stride apart).
        CHECK(worst_mean_rotation_change(*motion, *image) < 90.0 * M_PI / 180.0);
        auto twice = mirror_motion(*image, *map);
        REQUIRE(twice.ok());
        CHECK(rotation_difference(*twice, *motion) < 1e-6);
    }
}

TEST_CASE("mirror: a rig it cannot mirror is refused, naming the joint", "[motion][mirror]") {
    const Motion walk = sb::test::procedural_walk();
    SECTION("a side without its partner") {
        Motion lone = walk;
        const int right = lone.skeleton.find("RightHand");
        REQUIRE(right >= 0);
        lone.skeleton.joints[static_cast<size_t>(right)].name = "Gripper";
        auto map = make_mirror_map(lone);
        REQUIRE_FALSE(map.ok());
        CHECK(map.status().message().find("LeftHand") != std::string::npos);
        CHECK(map.status().message().find("RightHand") != std::string::npos);
    }
    SECTION("no sides at all") {
        Motion plain = walk;
        for (size_t j = 0; j < plain.skeleton.joints.size(); ++j)
            plain.skeleton.joints[j].name = "joint" + std::to_string(j);
        auto map = make_mirror_map(plain);
        REQUIRE_FALSE(map.ok());
        CHECK(map.status().message().find("no left/right joint pairs") != std::string::npos);
    }
    SECTION("a leg longer on one side") {
        Motion uneven = walk;
        const int shin = uneven.skeleton.find("RightLeg");
        REQUIRE(shin >= 0);
        uneven.skeleton.joints[static_cast<size_t>(shin)].offset.y *= 1.2;
        auto map = make_mirror_map(uneven);
        REQUIRE_FALSE(map.ok());
        CHECK(map.status().message().find("not left-right symmetric") != std::string::npos);
    }
}

TEST_CASE("mirror: a dataset with mirror images doubles its clips in each file's unit",
          "[motion][mirror]") {
    sb::test::TempDir dir;
    sb::test::WalkOptions options;
    options.frames = 120;
    for (int i = 0; i < 2; ++i) {
        options.start_heading = 0.3 + i;
        REQUIRE(write_bvh(dir.path() / ("walk" + std::to_string(i) + ".bvh"),
                          sb::test::procedural_walk(options))
                    .ok());
    }
    ClipOptions clips;
    clips.frames = 60;
    clips.stride = 20;
    auto plain = load_clips(dir.path(), clips);
    REQUIRE(plain.ok());
    clips.mirror = true;
    auto mirrored = load_clips(dir.path(), clips);
    REQUIRE(mirrored.ok());
    REQUIRE(mirrored->clips.size() == 2 * plain->clips.size());
    size_t images = 0;
    for (const Clip& clip : mirrored->clips) images += clip.mirrored ? 1 : 0;
    CHECK(images == plain->clips.size());
    for (size_t f = 0; f < mirrored->files.size(); ++f)
        CHECK(mirrored->files[f].clips == 2 * plain->files[f].clips);
    // An image clip carries its file's name (one privacy unit) and differs from the original.
    const Clip& original = mirrored->clips.front();
    const Clip* image = nullptr;
    for (const Clip& clip : mirrored->clips) {
        if (clip.mirrored && clip.file == original.file && clip.start_frame == original.start_frame)
            image = &clip;
    }
    REQUIRE(image != nullptr);
    double difference = 0;
    for (size_t i = 0; i < original.features.size(); ++i)
        difference = std::max(
            difference, static_cast<double>(std::abs(original.features[i] - image->features[i])));
    CHECK(difference > 0.01);
}

// Real motion capture, when SB_REAL_DATA names a folder of it (the development split's dev/,
// not in the repository): every take below it mirrors onto its partners' reflections within
// 2 mm, no joint twisted (Bandai-Namco dev split, 605 takes: worst 0.4 mm, 76 degrees).
TEST_CASE("mirror: every real take under SB_REAL_DATA mirrors untwisted",
          "[motion][mirror][real]") {
    const char* root = std::getenv("SB_REAL_DATA");
    if (root == nullptr || *root == '\0') {
        sb::test::skip("SB_REAL_DATA is not set: the real-data check did not run");
        return;
    }
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::recursive_directory_iterator(root)) {
        if (entry.is_regular_file() && entry.path().extension() == ".bvh")
            files.push_back(entry.path());
    }
    REQUIRE_FALSE(files.empty());
    for (const auto& file : files) {
        INFO(file.string());
        auto motion = read_bvh(file);
        REQUIRE(motion.ok());
        auto map = make_mirror_map(*motion);
        INFO(map.status().message());
        REQUIRE(map.ok());
        auto image = mirror_motion(*motion, *map);
        REQUIRE(image.ok());
        CHECK(mirror_position_error(*motion, *image, *map) < 0.002);
        CHECK(worst_mean_rotation_change(*motion, *image) < 90.0 * M_PI / 180.0);
    }
}
