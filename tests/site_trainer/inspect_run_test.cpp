// site_trainer inspect called in process: run_inspect's report, print() and the verdict.
#include <catch2/catch.hpp>
#include <fstream>
#include <sstream>

#include "common/motion/bvh.h"
#include "common/util/json.h"
#include "site_trainer/inspect_command.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

using namespace sb;

TEST_CASE("inspect in process: a failed file is a row of the report and fails the verdict",
          "[site][inspect]") {
    test::TempDir dir;
    test::WalkOptions walk;
    walk.frames = 200;
    REQUIRE(motion::write_bvh(dir / "walk.bvh", test::procedural_walk(walk)).ok());
    std::ofstream(dir / "broken.bvh") << "HIERARCHY\nROOT Hips\n{\n";

    site::InspectOptions options;
    options.data_dir = dir.path().string();
    const site::InspectReport report = site::run_inspect(options).value();
    REQUIRE(report.rows.size() == 2);
    CHECK(report.good == 1);
    CHECK(report.failed == 1);
    REQUIRE(report.layout.has_value());
    CHECK(report.clips > 0);
    const Status verdict = report.verdict();
    CHECK(verdict.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(verdict.message(), Catch::StartsWith("1 of 2 files failed (first: broken.bvh)"));

    std::ostringstream text;
    site::print(report, /*json=*/false, text);
    CHECK_THAT(text.str(), Catch::Contains("summary: 2 files, 1 ok, 1 failed; " +
                                           std::to_string(report.clips) + " clips"));
    std::ostringstream json;
    site::print(report, /*json=*/true, json);
    const json::Value parsed = json::parse(json.str()).value();
    CHECK(parsed.find("summary")->find("failed")->as_int() == 1);
    CHECK(parsed.find("summary")->find("feature_dim")->as_int() == report.layout->feature_dim());

    // The command's usage checks apply to the call.
    options.unit = "furlong";
    CHECK(site::run_inspect(options).status().code() == StatusCode::kInvalidArgument);
}
