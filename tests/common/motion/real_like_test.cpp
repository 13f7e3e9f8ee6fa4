// The BVH of real tools and datasets, as reproduced in tests/data/bvh/real_like (hierarchies,
// names, channel layouts, units, up axes and text quirks of real exports, our own motion; see
// the README there): each must read with the right unit and up axis, find its feet, stand at a
// human height, put its feet on the ground a plausible share of the time, and come back from its
// features within 1 mm (hip-relative joints) and 1 cm (root).
#include <algorithm>
#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "common/motion/bvh.h"
#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "tests/test_support.h"

using namespace sb::motion;

namespace {

struct Fixture {
    std::string file{};
    int frames = 0;  // frames in the file
    double fps = 0;
    int joints = 0;                             // after folding static roots
    LengthUnit unit = LengthUnit::kAuto;        // the unit it must be read in
    UpAxis up = UpAxis::kY;                     // the up axis it must be read with
    std::vector<std::string> contacts{};        // contact joints found by name
    LengthUnit force_unit = LengthUnit::kAuto;  // what the user must pass (inches)
    bool walks = true;   // the root walks on planted feet (not in place, more than a frame)
    std::string note{};  // a reader note it must carry ("" = none)
};

std::vector<Fixture> fixtures() {
    using V = std::vector<std::string>;
    const V lr_foot_toe = {"LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"};
    const V cmu_3dsmax = {"LeftAnkle", "LeftToe", "RightAnkle", "RightToe"};
    using U = LengthUnit;
    return {
        {.file = "bandai_namco.bvh",
         .frames = 90,
         .fps = 30,
         .joints = 21,
         .unit = U::kCentimetres,
         .contacts = {"Foot_L", "Toes_L", "Foot_R", "Toes_R"}},
        {.file = "blender_zup.bvh",
         .frames = 72,
         .fps = 24,
         .joints = 22,
         .unit = U::kMetres,
         .up = UpAxis::kZ,
         .contacts = {"foot.L", "toe.L", "foot.R", "toe.R"}},
        {.file = "cmu_3dsmax.bvh",
         .frames = 100,
         .fps = 120,
         .joints = 31,
         .unit = U::kCmu,
         .contacts = cmu_3dsmax},
        {.file = "cmu_cgspeed.bvh",
         .frames = 100,
         .fps = 120,
         .joints = 31,
         .unit = U::kCmu,
         .contacts = lr_foot_toe},
        {.file = "cmu_scaled_metres.bvh",
         .frames = 100,
         .fps = 120,
         .joints = 31,
         .unit = U::kMetres,
         .contacts = cmu_3dsmax},
        {.file = "lafan1.bvh",
         .frames = 120,
         .fps = 30,
         .joints = 22,
         .unit = U::kCentimetres,
         .contacts = {"LeftFoot", "LeftToe", "RightFoot", "RightToe"}},
        {.file = "mixamo.bvh",
         .frames = 60,
         .fps = 30,
         .joints = 55,
         .unit = U::kCentimetres,
         .contacts = {"mixamorig:LeftFoot", "mixamorig:LeftToeBase", "mixamorig:RightFoot",
                      "mixamorig:RightToeBase"}},
        {.file = "mocapbank.bvh",
         .frames = 100,
         .fps = 30,
         .joints = 19,
         .unit = U::kCentimetres,
         .contacts = {"LeftAnkle", "RightAnkle"}},
        {.file = "mocapnet_daz.bvh",
         .frames = 1,
         .fps = 25,
         .joints = 43,
         .unit = U::kCentimetres,
         .contacts = {"lFoot", "rFoot"},
         .walks = false},
        {.file = "perception_neuron.bvh",
         .frames = 40,
         .fps = 60,
         .joints = 59,
         .unit = U::kCentimetres,
         .contacts = {"LeftFoot", "RightFoot"}},
        {.file = "poser_daz.bvh",
         .frames = 100,
         .fps = 120,
         .joints = 20,
         .unit = U::kCentimetres,
         .contacts = {"lfoot", "rfoot"},
         .walks = false},
        {.file = "pymo_inches.bvh",
         .frames = 100,
         .fps = 120,
         .joints = 23,
         .unit = U::kInches,
         .contacts = lr_foot_toe,
         .force_unit = U::kInches},
        {.file = "rokoko_extra_frame.bvh",
         .frames = 61,
         .fps = 30,
         .joints = 55,
         .unit = U::kCentimetres,
         .contacts = lr_foot_toe,
         .note = "61 frame lines where 'Frames:' declares 60 (all 61 read)"},
        {.file = "smpl2bvh_zup.bvh",
         .frames = 90,
         .fps = 30,
         .joints = 24,
         .unit = U::kMetres,
         .up = UpAxis::kZ,
         .contacts = {"left_ankle", "left_foot", "right_ankle", "right_foot"}},
    };
}

std::filesystem::path fixture_path(const std::string& name) {
    return sb::test::data_dir() / "bvh" / "real_like" / name;
}

// Highest minus lowest joint in the first frame, along +Y: how tall the figure stands.
double standing_height(const Motion& motion) {
    std::vector<Vec3> p = forward_kinematics_frame(motion, 0);
    auto [lo, hi] = std::minmax_element(p.begin(), p.end(),
                                        [](const Vec3& a, const Vec3& b) { return a.y < b.y; });
    return hi->y - lo->y;
}

// Share of frames each contact channel says "on the ground".
std::vector<double> contact_shares(const PreparedFile& prepared) {
    const ChannelRange* range = prepared.layout.find_range("foot_contact");
    REQUIRE(range != nullptr);
    size_t f = static_cast<size_t>(prepared.layout.feature_dim());
    std::vector<double> out;
    for (int k = range->begin; k < range->end; ++k) {
        double on = 0;
        for (size_t t = 0; t < static_cast<size_t>(prepared.encoded.frames); ++t) {
            on += prepared.encoded.features[t * f + static_cast<size_t>(k)];
        }
        out.push_back(on / prepared.encoded.frames);
    }
    return out;
}

}  // namespace

TEST_CASE("real-like BVH: every fixture of the folder is covered by this test", "[motion][real]") {
    std::vector<std::string> listed;
    for (const Fixture& f : fixtures()) listed.push_back(f.file);
    for (const auto& entry : std::filesystem::directory_iterator(fixture_path(""))) {
        if (entry.path().extension() != ".bvh") continue;
        INFO(entry.path().filename().string());
        CHECK(std::count(listed.begin(), listed.end(), entry.path().filename().string()) == 1);
    }
}

TEST_CASE("real-like BVH: read with the right unit, up axis, feet and a human height",
          "[motion][real]") {
    for (const Fixture& f : fixtures()) {
        INFO(f.file);
        BvhReadOptions options;
        options.unit = f.force_unit;
        BvhReadInfo info;
        auto motion = read_bvh(fixture_path(f.file), options, &info);
        REQUIRE(motion.ok());
        CHECK(motion->frames() == f.frames);
        CHECK(motion->fps == f.fps);
        CHECK(motion->joints() == f.joints);
        CHECK(info.unit == f.unit);
        CHECK(motion->skeleton.file_unit_in_metres == Approx(metres_per_unit(f.unit)));
        CHECK(info.up == f.up);
        CHECK(motion->skeleton.file_up == f.up);
        // A person stands 1.0-2.2 m from the lowest to the highest joint: a wrong unit (CMU read
        // as centimetres: 0.25 m) or a wrong up axis (Z up read as Y: lying flat) fails here.
        double height = standing_height(*motion);
        CHECK(height > 1.0);
        CHECK(height < 2.2);
        if (f.note.empty()) {
            CHECK(info.notes.empty());
        } else {
            REQUIRE(info.notes.size() == 1);
            CHECK(info.notes[0] == f.note);
        }
        auto contacts = find_contact_joints(motion->skeleton);
        REQUIRE(contacts.ok());
        std::vector<std::string> names;
        for (int c : *contacts)
            names.push_back(motion->skeleton.joints[static_cast<size_t>(c)].name);
        CHECK(names == f.contacts);
    }
}

TEST_CASE("real-like BVH: inch files read as centimetres say how to read them", "[motion][real]") {
    BvhReadInfo info;
    auto motion = read_bvh(fixture_path("pymo_inches.bvh"), {}, &info);
    REQUIRE(motion.ok());
    CHECK(info.unit == LengthUnit::kCentimetres);
    CHECK(info.unit_detected);
    REQUIRE(info.notes.size() == 1);
    CHECK_THAT(info.notes[0],
               Catch::Contains("read as centimetres, the figure is 0.61 m tall: if "
                               "the file is in inches (1.55 m), read it with unit 'in'"));
}

TEST_CASE("real-like BVH: feet are on the ground a plausible share of a walk", "[motion][real]") {
    for (const Fixture& f : fixtures()) {
        if (!f.walks) continue;
        INFO(f.file);
        ClipOptions options;
        options.bvh.unit = f.force_unit;
        auto prepared = prepare_file(fixture_path(f.file), options);
        REQUIRE(prepared.ok());
        std::vector<double> shares = contact_shares(*prepared);
        REQUIRE(shares.size() == f.contacts.size());
        // The foot joints (first of each side): on the ground in 10-50% of the frames of these
        // walks. Misread units or axes put them there 0% (a Z-up figure lying down) or 55-65% of
        // the time (a figure 5 times too small moves too slowly to ever leave the ground).
        for (size_t k = 0; k < shares.size(); ++k) {
            INFO(f.contacts[k] << " on the ground " << 100 * shares[k] << "% of the frames");
            if (k != 0 && k != shares.size() / 2) continue;
            CHECK(shares[k] > 0.10);
            CHECK(shares[k] < 0.50);
        }
    }
}

TEST_CASE("real-like BVH: features decode back within 1 mm (joints) and 1 cm (root)",
          "[motion][real][features]") {
    sb::test::TempDir dir;
    for (const Fixture& f : fixtures()) {
        INFO(f.file);
        ClipOptions options;
        options.bvh.unit = f.force_unit;
        auto prepared = prepare_file(fixture_path(f.file), options);
        REQUIRE(prepared.ok());
        auto decoded =
            decode_motion(prepared->layout, prepared->encoded, prepared->resampled.skeleton);
        REQUIRE(decoded.ok());
        auto error = measure_motion_error(prepared->resampled, *decoded);
        REQUIRE(error.ok());
        CHECK(error->joint_max_mm < 1.0);
        CHECK(error->root_max_cm < 1.0);

        // Written as BVH it is back in the file's unit and up axis, and reads the same.
        auto out = dir / f.file;
        REQUIRE(write_bvh(out, *decoded).ok());
        BvhReadOptions again_options;
        again_options.unit = f.force_unit;
        BvhReadInfo info;
        auto again = read_bvh(out, again_options, &info);
        REQUIRE(again.ok());
        CHECK(info.unit == f.unit);
        CHECK(info.up == f.up);
        CHECK(again->skeleton.static_roots.size() == prepared->source.skeleton.static_roots.size());
        auto written_error = measure_motion_error(prepared->resampled, *again);
        REQUIRE(written_error.ok());
        CHECK(written_error->joint_max_mm < 1.0);
        CHECK(written_error->root_max_cm < 1.0);
    }
}
