#include "common/motion/features.h"

#include <catch2/catch.hpp>

#include "common/motion/bvh.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

struct RoundTripError {
    double joint_mm = 0;  // max hip-relative joint position error
    double root_cm = 0;   // max root position error
};

RoundTripError compare(const Motion& a, const Motion& b) {
    REQUIRE(a.frames() == b.frames());
    REQUIRE(a.joints() == b.joints());
    auto pa = forward_kinematics(a);
    auto pb = forward_kinematics(b);
    size_t j = static_cast<size_t>(a.joints());
    RoundTripError e;
    for (size_t t = 0; t < static_cast<size_t>(a.frames()); ++t) {
        e.root_cm = std::max(e.root_cm, 100 * norm(a.root_position[t] - b.root_position[t]));
        for (size_t k = 1; k < j; ++k) {
            Vec3 ra = pa[t * j + k] - pa[t * j];
            Vec3 rb = pb[t * j + k] - pb[t * j];
            e.joint_mm = std::max(e.joint_mm, 1000 * norm(ra - rb));
        }
    }
    return e;
}

Skeleton named(const std::vector<std::string>& names) {
    Skeleton s;
    for (size_t i = 0; i < names.size(); ++i) {
        Joint j;
        j.name = names[i];
        j.parent = i == 0 ? -1 : 0;
        j.offset = {0, -0.1, 0};
        s.joints.push_back(j);
    }
    return s;
}

std::vector<std::string> contact_names(const Skeleton& s) {
    auto found = find_contact_joints(s);
    REQUIRE(found.ok());
    std::vector<std::string> out;
    for (int i : *found) out.push_back(s.joints[static_cast<size_t>(i)].name);
    return out;
}

}  // namespace

TEST_CASE("features: foot joints are found in the naming conventions of real rigs",
          "[motion][features]") {
    using V = std::vector<std::string>;
    CHECK(contact_names(
              named({"Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToe_End",
                     "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"})) ==
          V{"LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"});
    CHECK(contact_names(named({"mixamorig:Hips", "mixamorig:LeftFoot", "mixamorig:LeftToeBase",
                               "mixamorig:RightFoot", "mixamorig:RightToeBase"})) ==
          V{"mixamorig:LeftFoot", "mixamorig:LeftToeBase", "mixamorig:RightFoot",
            "mixamorig:RightToeBase"});
    CHECK(contact_names(named({"pelvis", "l_hip", "l_knee", "l_ankle", "l_foot", "r_hip", "r_knee",
                               "r_ankle", "r_foot"})) == V{"l_ankle", "r_ankle"});
    CHECK(contact_names(named({"Hips", "LeftAnkle", "lToe", "RightAnkle", "rToe"})) ==
          V{"LeftAnkle", "lToe", "RightAnkle", "rToe"});
    CHECK(contact_names(named({"Bip01", "Bip01 Pelvis", "Bip01 L Foot", "Bip01 L Toe0",
                               "Bip01 R Foot", "Bip01 R Toe0"})) ==
          V{"Bip01 L Foot", "Bip01 L Toe0", "Bip01 R Foot", "Bip01 R Toe0"});
    CHECK(contact_names(named({"root", "foot.L", "toe.L", "foot.R", "toe.R"})) ==
          V{"foot.L", "toe.L", "foot.R", "toe.R"});
    CHECK(contact_names(named({"Hips", "LFoot", "RFoot"})) == V{"LFoot", "RFoot"});
    CHECK(contact_names(named({"hip", "lfoot", "rfoot", "lhand"})) == V{"lfoot", "rfoot"});
    // SMPL (smpl2bvh, AMASS): the ball of the foot is "left_foot", below "left_ankle".
    Skeleton smpl = named({"pelvis", "left_hip", "left_knee", "left_ankle", "left_foot",
                           "right_hip", "right_knee", "right_ankle", "right_foot"});
    for (int i : {2, 3, 4, 6, 7, 8}) smpl.joints[static_cast<size_t>(i)].parent = i - 1;
    CHECK(contact_names(smpl) == V{"left_ankle", "left_foot", "right_ankle", "right_foot"});
    // Not feet: forearms, "Root", a "Left" hand.
    auto none = find_contact_joints(named({"Root", "LeftHand", "RightHand", "LeftForeArm"}));
    REQUIRE_FALSE(none.ok());
    CHECK_THAT(none.status().message(), Catch::Contains("no left foot joint found by name"));
    CHECK_THAT(none.status().message(), Catch::Contains("LeftForeArm"));
    // Explicit contact joints for rigs with other names.
    FeatureOptions explicit_contacts;
    explicit_contacts.contact_joints = {"LeftHand", "RightHand"};
    auto layout = make_layout(named({"Root", "LeftHand", "RightHand"}), explicit_contacts);
    REQUIRE(layout.ok());
    CHECK(layout->contact_joints == V{"LeftHand", "RightHand"});
}

TEST_CASE("features: the layout has the documented channels", "[motion][features]") {
    auto layout = make_layout(sb::test::humanoid_skeleton());
    REQUIRE(layout.ok());
    int j = layout->joints();
    REQUIRE(j == 21);
    CHECK(layout->feature_dim() == 7 + 6 * (j - 1) + 4);
    CHECK(layout->condition_dim() == 3);
    CHECK(layout->find_range("root_height")->end == 1);
    CHECK(layout->find_range("foot_contact")->begin == 7 + 6 * (j - 1));
    auto mask = layout->contact_mask();
    CHECK(std::count(mask.begin(), mask.end(), true) == 4);
    CHECK(mask.back());
    CHECK_FALSE(mask[0]);
}

TEST_CASE("features: encode -> decode reproduces a procedural walk within 1 mm and 1 cm",
          "[motion][features]") {
    Motion walk = sb::test::procedural_walk({});  // 150 frames at 30 fps
    auto layout = make_layout(walk.skeleton);
    REQUIRE(layout.ok());
    auto encoded = encode_motion(*layout, walk);
    REQUIRE(encoded.ok());
    CHECK(encoded->frames == 150);
    CHECK(encoded->features.size() == size_t{150} * static_cast<size_t>(layout->feature_dim()));
    auto decoded = decode_motion(*layout, *encoded, walk.skeleton);
    REQUIRE(decoded.ok());
    RoundTripError e = compare(walk, *decoded);
    INFO("joint " << e.joint_mm << " mm, root " << e.root_cm << " cm");
    CHECK(e.joint_mm < 1.0);
    CHECK(e.root_cm < 1.0);
}

TEST_CASE("features: encode -> decode reproduces a 120 fps centimetre file resampled to 30 fps",
          "[motion][features]") {
    sb::test::WalkOptions o;
    o.fps = 120;
    o.frames = 600;
    o.turn_rate = 1.5;  // a tight curve: heading keeps changing
    o.reference_root = true;
    sb::test::TempDir dir;
    REQUIRE(write_bvh(dir / "walk.bvh", sb::test::procedural_walk(o)).ok());
    auto source = read_bvh(dir / "walk.bvh");
    REQUIRE(source.ok());
    CHECK(source->skeleton.file_unit_in_metres == 0.01);
    CHECK(source->skeleton.static_roots.size() == 1);
    auto m30 = resample(*source, 30);
    REQUIRE(m30.ok());
    auto layout = make_layout(m30->skeleton);
    REQUIRE(layout.ok());
    auto encoded = encode_motion(*layout, *m30);
    REQUIRE(encoded.ok());
    auto decoded = decode_motion(*layout, *encoded, m30->skeleton);
    REQUIRE(decoded.ok());
    RoundTripError e = compare(*m30, *decoded);
    INFO("joint " << e.joint_mm << " mm, root " << e.root_cm << " cm over " << m30->frames()
                  << " frames");
    CHECK(m30->frames() >= 150);
    CHECK(e.joint_mm < 1.0);
    CHECK(e.root_cm < 1.0);
    // The decoded motion writes back as BVH on the source skeleton, Reference root included.
    REQUIRE(write_bvh(dir / "decoded.bvh", *decoded).ok());
    auto again = read_bvh(dir / "decoded.bvh");
    REQUIRE(again.ok());
    CHECK(again->skeleton.static_roots.size() == 1);
    CHECK(compare(*decoded, *again).joint_mm < 0.01);
}

TEST_CASE("features: condition is velocity in the heading frame and yaw rate, per second",
          "[motion][features]") {
    sb::test::WalkOptions o;
    o.turn_rate = 0;
    o.start_heading = 1.0;  // walking diagonally in the world
    Motion walk = sb::test::procedural_walk(o);
    auto layout = make_layout(walk.skeleton);
    REQUIRE(layout.ok());
    auto encoded = encode_motion(*layout, walk);
    REQUIRE(encoded.ok());
    double forward = 0, sideways = 0, yaw = 0;
    for (int t = 0; t < encoded->frames; ++t) {
        const float* c = &encoded->condition[static_cast<size_t>(t) * 3];
        forward += c[1];
        sideways = std::max(sideways, std::fabs(static_cast<double>(c[0])));
        yaw = std::max(yaw, std::fabs(static_cast<double>(c[2])));
    }
    // The rig faces +Z: forward speed (1.2 m/s on average) is the z channel, whatever the heading.
    CHECK(forward / encoded->frames == Approx(1.2).epsilon(0.05));
    CHECK(sideways < 0.1);  // only the hip sway's effect on heading
    CHECK(yaw < 1.0);
    CHECK(encoded->start.heading == Approx(1.0).margin(0.1));
}

TEST_CASE("features: a foot is in contact when slow and near its lowest height",
          "[motion][features]") {
    // Standing (frames 0-49), gliding at 1.5 m/s (50-99), then standing 20 cm higher (100-149).
    Motion m = sb::test::procedural_walk({});
    size_t j = static_cast<size_t>(m.joints());
    for (size_t t = 0; t < 150; ++t) {
        double x = t < 50 ? 0.0 : (t < 100 ? 1.5 * static_cast<double>(t - 50) / 30 : 2.5);
        m.root_position[t] = {x, t < 100 ? 0.93 : 1.13, 0};
        for (size_t k = 0; k < j; ++k) m.local_rotation[t * j + k] = Quat::identity();
    }
    auto layout = make_layout(m.skeleton);
    REQUIRE(layout.ok());
    auto encoded = encode_motion(*layout, m);
    REQUIRE(encoded.ok());
    const ChannelRange* contacts = layout->find_range("foot_contact");
    size_t f = static_cast<size_t>(layout->feature_dim());
    for (int k = contacts->begin; k < contacts->end; ++k) {
        INFO("contact channel " << k);
        auto on = [&](size_t t) {
            return encoded->features[t * f + static_cast<size_t>(k)] > 0.5f;
        };
        for (size_t t = 0; t < 50; ++t) CHECK(on(t));
        for (size_t t = 51; t < 100; ++t) CHECK_FALSE(on(t));
        for (size_t t = 101; t < 150; ++t) CHECK_FALSE(on(t));
    }
}

TEST_CASE("features: encode refuses motions that do not fit the layout", "[motion][features]") {
    Motion walk = sb::test::procedural_walk({});
    auto layout = make_layout(walk.skeleton);
    REQUIRE(layout.ok());
    Motion fast = walk;
    fast.fps = 120;
    auto wrong_fps = encode_motion(*layout, fast);
    REQUIRE_FALSE(wrong_fps.ok());
    CHECK_THAT(wrong_fps.status().message(), Catch::Contains("resample it first"));
    Motion renamed = walk;
    renamed.skeleton.joints[2].name = "LeftKnee";
    auto wrong_names = encode_motion(*layout, renamed);
    REQUIRE_FALSE(wrong_names.ok());
    CHECK_THAT(wrong_names.status().message(),
               Catch::Contains("joint 2 is 'LeftLeg' in the layout and 'LeftKnee' in the motion"));
    EncodedMotion truncated = *encode_motion(*layout, walk);
    truncated.features.pop_back();
    CHECK_FALSE(decode_motion(*layout, truncated).ok());
}

TEST_CASE("features: layout JSON round trip, equality and differences in words",
          "[motion][features]") {
    auto layout = make_layout(sb::test::humanoid_skeleton());
    REQUIRE(layout.ok());
    std::string text = sb::json::dump(layout->to_json());
    auto parsed = sb::json::parse(text);
    REQUIRE(parsed.ok());
    auto back = FeatureLayout::from_json(*parsed);
    REQUIRE(back.ok());
    CHECK(*back == *layout);
    CHECK(sb::json::dump(back->to_json()) == text);
    CHECK(describe_difference(*layout, *back).empty());
    // Y-up layouts carry no up axis (as before the reader knew others); a Z-up one keeps it.
    CHECK(text.find("file_up") == std::string::npos);
    FeatureLayout z_up = *layout;
    z_up.skeleton.file_up = UpAxis::kZ;
    auto z_parsed = sb::json::parse(sb::json::dump(z_up.to_json()));
    REQUIRE(z_parsed.ok());
    auto z_back = FeatureLayout::from_json(*z_parsed);
    REQUIRE(z_back.ok());
    CHECK(z_back->skeleton.file_up == UpAxis::kZ);
    CHECK(*z_back == z_up);
    sb::json::Value bad_up = z_up.to_json();
    bad_up.as_object()["skeleton"].as_object()["file_up"] = std::string("auto");
    auto refused = FeatureLayout::from_json(bad_up);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(),
               Catch::Contains("file_up must be one of Y, Z, -Y, -Z, X, -X"));

    // Another actor of the same rig: bones 10% longer is compatible.
    FeatureLayout taller = *layout;
    for (Joint& j : taller.skeleton.joints) j.offset = j.offset * 1.1;
    CHECK(describe_difference(*layout, taller).empty());
    CHECK_FALSE(*layout == taller);

    FeatureLayout renamed = *layout;
    renamed.skeleton.joints[7].name = "RightKnee";
    CHECK(describe_difference(*layout, renamed) ==
          "skeleton: joint 7 is 'RightFoot' in A and 'RightKnee' in B");
    CHECK(describe_difference(*layout, renamed, "model 'walk'", "model 'limp'") ==
          "skeleton: joint 7 is 'RightFoot' in model 'walk' and 'RightKnee' in model 'limp'");
    FeatureLayout reparented = *layout;
    reparented.skeleton.joints[13].parent = 9;
    CHECK_THAT(
        describe_difference(*layout, reparented),
        Catch::Contains("joint 13 'LeftShoulder' has parent 'Spine1' in A and 'Spine' in B"));
    FeatureLayout a_pose = *layout;
    a_pose.skeleton.joints[14].offset = {0.09, -0.09, 0};  // LeftArm pointing down 45 degrees
    CHECK_THAT(describe_difference(*layout, a_pose),
               Catch::Contains("joint 'LeftArm' rest direction differs by 45 degrees"));
    FeatureLayout other_contacts = *layout;
    other_contacts.contact_joints.pop_back();
    CHECK_THAT(describe_difference(*layout, other_contacts), Catch::Contains("contact joints are"));
    FeatureLayout other_fps = *layout;
    other_fps.fps = 60;
    CHECK(describe_difference(*layout, other_fps) == "features at 30 fps in A and 60 fps in B");

    // The strict reader refuses damaged layouts with the field named.
    auto refuse = [&](const std::function<void(sb::json::Object&)>& damage,
                      const std::string& expected) {
        sb::json::Value v = layout->to_json();
        damage(v.as_object());
        auto r = FeatureLayout::from_json(v);
        REQUIRE_FALSE(r.ok());
        CHECK_THAT(r.status().message(), Catch::Contains(expected));
    };
    refuse([](sb::json::Object& o) { o["extra"] = 1; }, "extra");
    refuse([](sb::json::Object& o) { o["version"] = 2; }, "layout version 2 is not supported");
    refuse([](sb::json::Object& o) { o["feature_dim"] = 5; }, "do not match its ranges");
    refuse([](sb::json::Object& o) { o["contact_joints"] = sb::json::Array{"Tail"}; },
           "contact joint 'Tail' is not a joint");
    refuse([](sb::json::Object& o) { o["features"].as_array()[1].as_object()["end"] = 8; },
           "ranges do not match");
    refuse(
        [](sb::json::Object& o) {
            o["skeleton"].as_object()["joints"].as_array()[3].as_object()["parent"] = 7;
        },
        "parents must come before their children");
    refuse([](sb::json::Object& o) { o["up_axis"] = "Z"; }, "up_axis");
}
