#include "common/motion/joint_names.h"

#include <catch2/catch.hpp>
#include <filesystem>

#include "common/motion/bvh.h"
#include "common/motion/features.h"
#include "tests/test_support.h"

using namespace sb::motion;

TEST_CASE("joint names: namespaces are stripped, the set and the length are enforced",
          "[motion][joint-names]") {
    CHECK(published_joint_name("mixamorig:Hips") == "Hips");
    CHECK(published_joint_name("Character1:ns:LeftFoot") == "LeftFoot");
    CHECK(published_joint_name("Armature|Hips") == "Hips");
    CHECK(published_joint_name("Hips") == "Hips");
    CHECK(published_joint_name("Hips:") == "Hips:");  // nothing after it: kept, then refused
    CHECK(same_joint_name("mixamorig:Hips", "Hips"));
    CHECK_FALSE(same_joint_name("mixamorig:Hips", "Spine"));

    for (const char* good : {"Hips", "Bip01 L Foot", "spine.001", "upper_arm.L", "Toes_R", "l-knee",
                             "RightHandMiddle3", "abcdefghijklmnopqrstuvwxyz012345"}) {
        INFO(good);
        CHECK(check_joint_name(good).ok());
    }
    struct Bad {
        std::string name;
        std::string cause;
    };
    for (const Bad& bad : {Bad{"", "is empty"},
                           Bad{"abcdefghijklmnopqrstuvwxyz0123456", "is 33 bytes, more than 32"},
                           Bad{"Jane Doe, 1960", "holds a character other than"},
                           Bad{"Hips:", "holds a character other than"},
                           Bad{"Kopf\xc3\xa4", "holds a character other than"},
                           Bad{" Hips", "has a space at its start or end or two in a row"},
                           Bad{"Left  Foot", "has a space at its start or end or two in a row"}}) {
        INFO(bad.name);
        const sb::Status status = check_joint_name(bad.name);
        REQUIRE_FALSE(status.ok());
        CHECK(status.code() == sb::StatusCode::kInvalidArgument);
        CHECK_THAT(status.message(), Catch::Contains(bad.cause));
        CHECK_THAT(status.message(), Catch::Contains("rename it in every training file"));
        // The suggestion is itself a name that may be published.
        CHECK(check_joint_name(suggested_joint_name(bad.name)).ok());
    }
    CHECK(suggested_joint_name("Jane Doe, 1960") == "Jane Doe_ 1960");
    CHECK(suggested_joint_name("Kopf\xc3\xa4") == "Kopf__");
    // Bytes that are not text are quoted escaped, never as they are.
    CHECK_THAT(check_joint_name("a\x01"
                                "b")
                   .message(),
               Catch::Contains("'a\\x01b'"));
}

TEST_CASE(
    "joint names: every real-like rig and valid file publishes, Mixamo without its "
    "namespace",
    "[motion][joint-names]") {
    int files = 0;
    for (const char* kind : {"real_like", "valid"}) {
        for (const auto& entry :
             std::filesystem::directory_iterator(sb::test::data_dir() / "bvh" / kind)) {
            if (entry.path().extension() != ".bvh") continue;
            INFO(entry.path().filename().string());
            BvhReadOptions options;
            if (entry.path().filename() == "pymo_inches.bvh") options.unit = LengthUnit::kInches;
            auto motion = read_bvh(entry.path(), options);
            REQUIRE(motion.ok());
            FeatureOptions features;
            // Rigs without foot names get their contact joints named (as inspect users would).
            auto layout = make_layout(motion->skeleton, features);
            if (!layout.ok() && layout.status().message().find("foot joint") != std::string::npos) {
                features.contact_joints = {motion->skeleton.joints.back().name};
                layout = make_layout(motion->skeleton, features);
            }
            INFO(layout.status().message());
            REQUIRE(layout.ok());
            for (const Joint& joint : layout->skeleton.joints) {
                CHECK(check_joint_name(joint.name).ok());
            }
            // The file's own skeleton still encodes against it (names match once published).
            CHECK(describe_skeleton_difference(layout->skeleton, motion->skeleton).empty());
            ++files;
        }
    }
    CHECK(files >= 18);
    auto mixamo = read_bvh(sb::test::data_dir() / "bvh" / "real_like" / "mixamo.bvh");
    REQUIRE(mixamo.ok());
    auto layout = make_layout(mixamo->skeleton);
    REQUIRE(layout.ok());
    CHECK(layout->skeleton.joints[0].name == "Hips");
    CHECK(layout->contact_joints ==
          std::vector<std::string>{"LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"});
}

TEST_CASE("joint names: a layout refuses a name it cannot publish, and two that publish alike",
          "[motion][joint-names]") {
    auto motion = read_bvh(sb::test::data_dir() / "bvh" / "real_like" / "lafan1.bvh");
    REQUIRE(motion.ok());
    Skeleton renamed = motion->skeleton;
    renamed.joints[1].name = "Patient Jane Doe, born 1960-01-01";
    auto refused = make_layout(renamed);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(),
               Catch::Contains("joint name 'Patient Jane Doe, born 1960-01-01' is 33 bytes"));
    Skeleton twice = motion->skeleton;
    twice.joints[1].name = "a:LeftUpLeg";
    twice.joints[5].name = "b:LeftUpLeg";
    CHECK_THAT(make_layout(twice).status().message(),
               Catch::Contains("joints 'a:LeftUpLeg' and 'b:LeftUpLeg' would both be published as "
                               "'LeftUpLeg'"));
    // A manifest's layout with such a name is refused when read.
    auto layout = make_layout(motion->skeleton);
    REQUIRE(layout.ok());
    sb::json::Value json = layout->to_json();
    auto& joints = json.as_object()["skeleton"].as_object()["joints"].as_array();
    joints[2].as_object()["name"] = std::string("Jane Doe; diagnosis: stroke");
    auto read = FeatureLayout::from_json(json);
    REQUIRE_FALSE(read.ok());
    CHECK_THAT(read.status().message(), Catch::Contains("layout joint 2: joint name"));
}
