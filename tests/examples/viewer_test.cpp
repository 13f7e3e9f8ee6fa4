// The pages' data as `render html` and `render audit` embed it (examples/viewer), without a
// browser: escaping and base64, the motions' positions, contacts, acceleration and keyframes,
// the transfer JSON they come from, and the audit data against `coordinator audit report --json`.
// What the pages do with it is tested in headless Chromium (viewer/*.mjs).
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>

#include "common/motion/features.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "examples/synth_motion/gait.h"
#include "examples/viewer/audit_page.h"
#include "examples/viewer/html.h"
#include "examples/viewer/motion_page.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;

namespace {

std::vector<unsigned char> unbase64(const std::string& text) {
    auto value = [](char c) -> int {
        if (c >= 'A' && c <= 'Z') return c - 'A';
        if (c >= 'a' && c <= 'z') return c - 'a' + 26;
        if (c >= '0' && c <= '9') return c - '0' + 52;
        return c == '+' ? 62 : 63;
    };
    std::vector<unsigned char> out;
    for (size_t i = 0; i + 4 <= text.size(); i += 4) {
        const int v = (value(text[i]) << 18) | (value(text[i + 1]) << 12) |
                      ((text[i + 2] == '=' ? 0 : value(text[i + 2])) << 6) |
                      (text[i + 3] == '=' ? 0 : value(text[i + 3]));
        out.push_back(static_cast<unsigned char>(v >> 16));
        if (text[i + 2] != '=') out.push_back(static_cast<unsigned char>((v >> 8) & 0xff));
        if (text[i + 3] != '=') out.push_back(static_cast<unsigned char>(v & 0xff));
    }
    return out;
}

motion::Motion walk(int frames, double fps = 30, uint64_t seed = 3) {
    synth::WalkOptions options;
    options.frames = frames;
    options.fps = fps;
    options.seed = seed;
    return synth::generate_walk(options).value().motion;
}

viewer::PageMotion page_motion(motion::Motion m, const std::string& label) {
    viewer::PageMotion pm;
    pm.label = label;
    pm.file = label + ".bvh";
    pm.source_fps = m.fps;
    pm.source_frames = m.frames();
    pm.motion = std::move(m);
    return pm;
}

}  // namespace

TEST_CASE("viewer: base64 gives RFC 4648's test vectors", "[viewer]") {
    auto encode = [](std::string_view text) {
        return viewer::base64({reinterpret_cast<const unsigned char*>(text.data()), text.size()});
    };
    CHECK(encode("") == "");
    CHECK(encode("f") == "Zg==");
    CHECK(encode("fo") == "Zm8=");
    CHECK(encode("foo") == "Zm9v");
    CHECK(encode("foob") == "Zm9vYg==");
    CHECK(encode("fooba") == "Zm9vYmE=");
    CHECK(encode("foobar") == "Zm9vYmFy");
}

TEST_CASE("viewer: text from files cannot end the page's script or make markup", "[viewer]") {
    const std::string label = "walk</script><script>alert(1)</script><!--";
    json::Object o;
    o["label"] = label;
    const std::string embedded = viewer::json_for_script(o);
    CHECK(embedded.find('<') == std::string::npos);
    CHECK(json::parse(embedded).value().find("label")->as_string() == label);
    CHECK(viewer::escape_html("<b a=\"1\">&'") == "&lt;b a=&quot;1&quot;&gt;&amp;&#39;");
}

TEST_CASE("viewer: a template is filled in one pass, and a missing field is an error", "[viewer]") {
    const auto page = viewer::fill_template("<h1>@TITLE@</h1>@DATA@ mail@example @TITLE@",
                                            {{"TITLE", "@DATA@"}, {"DATA", "{}"}});
    REQUIRE(page.ok());
    CHECK(page.value() == "<h1>@DATA@</h1>{} mail@example @DATA@");
    CHECK_THAT(viewer::fill_template("@TITLE@ @SCRIPT@", {{"TITLE", "x"}}).status().message(),
               Catch::Contains("@SCRIPT@"));
    CHECK_THAT(viewer::fill_template("@TITLE@", {{"TITLE", "x"}, {"DATA", "y"}}).status().message(),
               Catch::Contains("no @DATA@"));
}

TEST_CASE("viewer: the page data holds each motion's joints where forward kinematics puts them",
          "[viewer]") {
    const motion::Motion m = walk(90);
    const auto data = viewer::motion_page_data({page_motion(m, "a")});
    REQUIRE(data.ok());
    const json::Value& item = data->find("motions")->as_array().at(0);
    CHECK(data->find("fps")->as_double() == 30.0);
    CHECK(item.find("frames")->as_int() == 90);
    REQUIRE(item.find("joints")->as_array().size() == 22);
    CHECK(item.find("parents")->as_array().at(0).as_int() == -1);

    const auto root = unbase64(item.find("root")->as_string());
    const auto body = unbase64(item.find("body")->as_string());
    REQUIRE(root.size() == 90u * 3 * 4);
    REQUIRE(body.size() == 90u * 21 * 3 * 2);
    const double scale = item.find("body_scale")->as_double();
    const auto world = motion::forward_kinematics(m);
    double worst = 0;
    for (size_t t = 0; t < 90; ++t) {
        float r[3];
        std::memcpy(r, root.data() + t * 12, 12);  // little-endian, as this machine
        for (size_t j = 0; j < 22; ++j) {
            const motion::Vec3& p = world[t * 22 + j];
            for (size_t a = 0; a < 3; ++a) {
                double v = r[a];
                if (j > 0) {
                    int16_t q = 0;
                    std::memcpy(&q, body.data() + ((t * 21 + (j - 1)) * 3 + a) * 2, 2);
                    v += q * scale;
                }
                const double expected = a == 0 ? p.x : a == 1 ? p.y : p.z;
                worst = std::max(worst, std::abs(v - expected));
            }
        }
    }
    CHECK(worst < 1e-4);  // metres: float32 roots, int16 offsets well under 0.1 mm apart
}

TEST_CASE("viewer: foot contacts are the features' contact flags, as runs of frames", "[viewer]") {
    const motion::Motion m = walk(120);
    const json::Value data = viewer::motion_page_data({page_motion(m, "a")}).value();
    const json::Array& contacts =
        data.find("motions")->as_array().at(0).find("contacts")->as_array();
    const auto layout = motion::make_layout(m.skeleton).value();
    const auto encoded = motion::encode_motion(layout, m).value();
    const size_t features = static_cast<size_t>(layout.feature_dim());
    const size_t begin = static_cast<size_t>(layout.find_range("foot_contact")->begin);
    REQUIRE(contacts.size() == layout.contact_joints.size());
    int down_frames = 0;
    for (size_t k = 0; k < contacts.size(); ++k) {
        CHECK(contacts[k].find("joint")->as_string() == layout.contact_joints[k]);
        CHECK(contacts[k].find("side")->as_string() ==
              (k < contacts.size() / 2 ? "left" : "right"));
        std::vector<bool> down(120, false);
        for (const json::Value& run : contacts[k].find("runs")->as_array()) {
            for (int64_t t = run.as_array()[0].as_int(); t < run.as_array()[1].as_int(); ++t) {
                down[static_cast<size_t>(t)] = true;
            }
        }
        for (size_t t = 0; t < 120; ++t) {
            INFO(layout.contact_joints[k] << " frame " << t);
            CHECK(down[t] == (encoded.features[t * features + begin + k] > 0.5f));
            down_frames += down[t] ? 1 : 0;
        }
    }
    CHECK(down_frames > 0);  // a walk has its feet on the ground
}

TEST_CASE("viewer: acceleration per frame is the mean over joints, none at the ends", "[viewer]") {
    // A motion whose every joint moves with constant acceleration 2 m/s^2 along x.
    motion::Motion m = walk(30);
    for (int t = 0; t < m.frames(); ++t) {
        const double s = t / m.fps;
        m.root_position[static_cast<size_t>(t)] = {s * s, 1.0, 0.0};  // x = a t^2 / 2, a = 2
        for (int j = 0; j < m.joints(); ++j) {
            m.local_rotation[static_cast<size_t>(t * m.joints() + j)] = motion::Quat{};
        }
    }
    const json::Value data = viewer::motion_page_data({page_motion(m, "a")}).value();
    const json::Array& a = data.find("motions")->as_array().at(0).find("acceleration")->as_array();
    REQUIRE(a.size() == 30);
    CHECK(a.front().is_null());
    CHECK(a.back().is_null());
    for (size_t t = 1; t + 1 < a.size(); ++t) CHECK(a[t].as_double() == Approx(2.0).margin(2e-3));
}

TEST_CASE("viewer: keyframes outside their motion and mixed frame rates are refused", "[viewer]") {
    viewer::PageMotion a = page_motion(walk(60), "a");
    a.keyframes = std::vector<int>{10, 60};
    a.keyframes_from = "a.json";
    CHECK_THAT(viewer::motion_page_data({a}).status().message(),
               Catch::Contains("a.json: keyframe 60 is outside a.bvh (60 frames)"));
    CHECK_THAT(
        viewer::motion_page_data({page_motion(walk(60), "a"), page_motion(walk(60, 60), "b")})
            .status()
            .message(),
        Catch::Contains("b.bvh: at 60"));
    CHECK(viewer::rescale_frames({0, 10, 29}, 30, 60, 60) == std::vector<int>{0, 20, 58});
    CHECK(viewer::rescale_frames({29}, 30, 120, 100) == std::vector<int>{99});  // kept inside
}

TEST_CASE("viewer: keyframes are read from `coordinator transfer --json`, or refused clearly",
          "[viewer]") {
    test::TempDir dir("sbviewer");
    const fs::path good = dir / "good.json";
    REQUIRE(
        util::write_file_atomic(
            good, "progress\n{\"output\":\"out.bvh\",\"fps_out\":30,\"keyframe_frames\":[4,40]}\n")
            .ok());
    const auto keys = viewer::read_transfer_keyframes(good);
    REQUIRE(keys.ok());
    CHECK(keys->output == "out.bvh");
    CHECK(keys->frames == std::vector<int>{4, 40});
    const fs::path old = dir / "old.json";
    REQUIRE(util::write_file_atomic(old, "{\"output\":\"out.bvh\",\"fps_out\":30}").ok());
    CHECK_THAT(viewer::read_transfer_keyframes(old).status().message(),
               Catch::Contains("no \"keyframe_frames\""));
    const fs::path text = dir / "text.json";
    REQUIRE(util::write_file_atomic(text, "wrote out.bvh: 300 frames\n").ok());
    CHECK_THAT(viewer::read_transfer_keyframes(text).status().message(),
               Catch::Contains("not the JSON of `coordinator transfer --json`"));
}

TEST_CASE("viewer: the audit data is `coordinator audit report --json`, a broken chain shown",
          "[viewer]") {
    test::TempDir dir("sbviewer");
    const fs::path store = dir / "store";
    const std::string coordinator = test::executable("coordinator").string();
    REQUIRE(test::run_process({coordinator, "init", "--store", store.string()}).exit_code == 0);
    for (const std::string name : {"riverside", "hillcrest"}) {
        const fs::path keys = dir / ("keys-" + name);
        REQUIRE(test::run_process(
                    {test::executable("site_trainer").string(), "keygen", "--out", keys.string()})
                    .exit_code == 0);
        REQUIRE(test::run_process({coordinator, "sites", "add", "--store", store.string(), "--name",
                                   name, "--pub", (keys / "site.pub").string()})
                    .exit_code == 0);
    }
    auto report_json = [&]() {
        const auto run = test::run_process(
            {coordinator, "audit", "report", "--store", store.string(), "--json"});
        REQUIRE(run.exit_code == 0);
        return json::parse(run.out).value();
    };

    const auto audit = viewer::read_audit(store, {});
    REQUIRE(audit.ok());
    CHECK(audit->report == report_json());
    CHECK(audit->chain_ok);
    CHECK(audit->records == audit->report.find("records")->as_int());
    const auto verify =
        test::run_process({coordinator, "audit", "verify", "--store", store.string(), "--json"});
    CHECK(audit->head_hash == json::parse(verify.out).value().find("last_hash")->as_string());
    REQUIRE(!audit->hashes.empty());  // the operator's records, by seq

    // One edited record: the chain breaks there and the data says where.
    const fs::path log = store / "audit.log";
    std::string text = util::read_file(log, 1 << 20).value();
    const size_t at = text.find("hillcrest");
    REQUIRE(at != std::string::npos);
    text.replace(at, 9, "hillcrast");
    REQUIRE(util::write_file_atomic(log, text).ok());
    const auto broken = viewer::read_audit(store, {});
    REQUIRE(broken.ok());
    CHECK_FALSE(broken->chain_ok);
    CHECK(broken->report == report_json());
    const auto verify_broken = json::parse(test::run_process({coordinator, "audit", "verify",
                                                              "--store", store.string(), "--json"})
                                               .out)
                                   .value();
    CHECK(broken->bad_line == verify_broken.find("bad_line")->as_int());
    CHECK(broken->problem == verify_broken.find("problem")->as_string());
    const json::Value page = viewer::audit_page_data(*broken);
    CHECK_FALSE(page.find("verify")->find("ok")->as_bool());
    CHECK(page.find("verify")->find("bad_line")->as_int() == broken->bad_line);

    CHECK_THAT(viewer::read_audit(dir / "nowhere", {}).status().message(),
               Catch::Contains("nowhere"));
}
