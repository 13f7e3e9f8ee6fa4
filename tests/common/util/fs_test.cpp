#include "common/util/fs.h"

#include <sys/stat.h>

#include <catch2/catch.hpp>

#include "tests/test_support.h"

TEST_CASE("fs: atomic write replaces the file and leaves no temporary behind", "[util][fs]") {
    sb::test::TempDir dir;
    auto path = dir / "file.txt";
    REQUIRE(sb::util::write_file_atomic(path, "first").ok());
    REQUIRE(sb::util::write_file_atomic(path, "second", 0600).ok());
    CHECK(sb::util::read_file(path, 100).value() == "second");
    struct stat st {};
    REQUIRE(::stat(path.c_str(), &st) == 0);
    CHECK((st.st_mode & 0777) == 0600);
    int entries = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
        (void)e;
        ++entries;
    }
    CHECK(entries == 1);
}

TEST_CASE("fs: read_file refuses oversized and missing files", "[util][fs]") {
    sb::test::TempDir dir;
    auto path = dir / "big";
    REQUIRE(sb::util::write_file_atomic(path, std::string(1000, 'x')).ok());
    auto r = sb::util::read_file(path, 999);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().message().find("limit of 999") != std::string::npos);
    CHECK(sb::util::read_file(dir / "missing", 10).status().code() == sb::StatusCode::kNotFound);
    CHECK_FALSE(sb::util::write_file_atomic(dir / "no" / "such" / "dir", "x").ok());
}
