#include "common/util/cli.h"

#include <catch2/catch.hpp>

TEST_CASE("cli: options parse into config fields and keep defaults", "[util][cli]") {
    std::string data;
    int steps = 100;
    double alpha = 1.0;
    bool json = false;
    sb::cli::Command cmd("t train --data DIR", "trains");
    cmd.add_string("--data", "DIR", "data", &data, /*required=*/true)
        .add_int("--steps", "N", "steps", &steps, 1, 1000)
        .add_double("--alpha", "A", "step", &alpha, 0.0, 10.0)
        .add_flag("--json", "json", &json);
    REQUIRE(cmd.parse({"--data", "d", "--alpha=0.5", "--json"}).ok());
    CHECK(data == "d");
    CHECK(steps == 100);
    CHECK(alpha == 0.5);
    CHECK(json);
    CHECK(cmd.given("--alpha"));
    CHECK_FALSE(cmd.given("--steps"));
}

TEST_CASE("cli: a repeatable option collects every value in order", "[util][cli]") {
    std::vector<std::string> motions;
    std::string out;
    sb::cli::Command cmd("t render --motion F ...", "renders");
    cmd.add_string_list("--motion", "F", "motion", &motions).add_string("--out", "F", "out", &out);
    REQUIRE(cmd.parse({"--motion", "a.bvh", "--out", "x.png", "--motion=b.bvh"}).ok());
    CHECK(motions == std::vector<std::string>{"a.bvh", "b.bvh"});
    CHECK(cmd.help().find("(repeatable)") != std::string::npos);
    std::vector<std::string> none;
    sb::cli::Command empty("t", "t");
    empty.add_string_list("--motion", "F", "motion", &none);
    REQUIRE(empty.parse({}).ok());
    CHECK(none.empty());
}

TEST_CASE("cli: usage errors say what is wrong", "[util][cli]") {
    std::string data;
    int steps = 1;
    auto make = [&] {
        sb::cli::Command cmd("t", "t");
        cmd.add_string("--data", "DIR", "data", &data, true)
            .add_int("--steps", "N", "s", &steps, 1, 10);
        return cmd;
    };
    CHECK(make().parse({}).message() == "missing required option --data DIR");
    CHECK(make().parse({"--data", "x", "--steps", "abc"}).message() ==
          "--steps: expected an integer, got 'abc'");
    CHECK(make().parse({"--data", "x", "--steps", "11"}).message() ==
          "--steps: 11 is outside [1, 10]");
    CHECK(make().parse({"--data"}).message() == "--data needs a value DIR");
    CHECK(make().parse({"--bogus"}).message() == "unknown option '--bogus' (see --help)");
    auto help = make();
    REQUIRE(help.parse({"--help"}).ok());
    CHECK(help.help_requested());
    CHECK(help.help().find("--steps N") != std::string::npos);
}

TEST_CASE("cli: run maps outcomes to exit codes", "[util][cli]") {
    sb::cli::Command cmd("t", "t");
    CHECK(sb::cli::run("t", cmd, {}, nullptr, [] { return sb::Status(); }) == 0);
    sb::cli::Command c2("t", "t");
    CHECK(sb::cli::run("t", c2, {}, nullptr, [] { return sb::Status::io_error("x"); }) == 1);
    sb::cli::Command c3("t", "t");
    CHECK(sb::cli::run("t", c3, {"--nope"}, nullptr, [] { return sb::Status(); }) == 2);
    sb::cli::Command c4("t", "t");
    CHECK(sb::cli::run(
              "t", c4, {}, [] { return sb::Status::invalid_argument("bad"); },
              [] { return sb::Status(); }) == 2);
    sb::cli::Command c5("t", "t");
    CHECK(sb::cli::run("t", c5, {}, nullptr,
                       []() -> sb::Status { throw std::runtime_error("x"); }) == 1);
}
