#include "coordinator/store/model_store.h"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "tests/test_support.h"

namespace fs = std::filesystem;
using sb::coord::find_model;
using sb::coord::list_models;

namespace {

void make_version(const fs::path& store, const std::string& style, const std::string& version) {
    const fs::path dir = store / "models" / style / version;
    fs::create_directories(dir);
    std::ofstream(dir / "manifest.json") << "{}";
}

}  // namespace

TEST_CASE("model store: the latest version is the highest number, not the last name",
          "[coordinator]") {
    sb::test::TempDir store;
    make_version(store.path(), "happy", "2");
    make_version(store.path(), "happy", "10");
    make_version(store.path(), "happy", "9");
    make_version(store.path(), "angry", "1");
    // Not models: a staging directory, a file, a leading-zero name, a bad style name.
    fs::create_directories(store / "models" / "happy" / ".staging-3");
    std::ofstream(store / "models" / "happy" / "11") << "a file";
    fs::create_directories(store / "models" / "happy" / "012");
    fs::create_directories(store / "models" / "Bad Style" / "1");

    const auto latest = find_model(store.path(), "happy").value();
    CHECK(latest.version == 10);
    CHECK(latest.dir == store / "models" / "happy" / "10");
    CHECK(find_model(store.path(), "happy", 9).value().version == 9);

    const auto all = list_models(store.path()).value();
    REQUIRE(all.size() == 4);
    CHECK(all[0].style == "angry");
    CHECK(all[1].version == 2);
    CHECK(all[3].version == 10);
}

TEST_CASE("model store: missing styles and versions say what exists", "[coordinator]") {
    sb::test::TempDir store;
    make_version(store.path(), "happy", "1");
    make_version(store.path(), "sad", "1");
    make_version(store.path(), "sad", "2");
    fs::create_directories(store / "models" / "empty");

    auto style = find_model(store.path(), "jazz");
    REQUIRE_FALSE(style.ok());
    CHECK(style.status().code() == sb::StatusCode::kNotFound);
    CHECK(style.status().message().find("styles: empty, happy, sad") != std::string::npos);

    auto version = find_model(store.path(), "sad", 3);
    REQUIRE_FALSE(version.ok());
    CHECK(version.status().message().find("versions: 1, 2") != std::string::npos);

    auto empty = find_model(store.path(), "empty");
    REQUIRE_FALSE(empty.ok());
    CHECK(empty.status().message().find("no published version") != std::string::npos);

    // A name that could escape the store is refused before touching the file system.
    auto escape = find_model(store.path(), "../sad");
    REQUIRE_FALSE(escape.ok());
    CHECK(escape.status().code() == sb::StatusCode::kInvalidArgument);

    sb::test::TempDir not_a_store;
    auto none = list_models(not_a_store.path());
    REQUIRE_FALSE(none.ok());
    CHECK(none.status().message().find("no models/ directory") != std::string::npos);
}
