#include "common/util/fs.h"

#include <sys/stat.h>

#include <catch2/catch.hpp>

#include "tests/test_support.h"

TEST_CASE("fs: atomic write replaces the file and leaves no temporary behind", "[util][fs]") {
    sb::test::TempDir dir;
    auto path = dir / "file.txt";
    REQUIRE(sb::util::write_file_atomic(path, "first").ok());
    REQUIRE(sb::util::write_file_atomic(path, "second", sb::util::FileAccess::kOwnerOnly).ok());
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

namespace {

unsigned mode_of(const std::filesystem::path& path) {
    struct stat st {};
    REQUIRE(::stat(path.c_str(), &st) == 0);
    return st.st_mode & 0777;
}

// Sets the process's umask for its lifetime.
class ScopedUmask {
public:
    explicit ScopedUmask(mode_t mask) : old_(::umask(mask)) {}
    ~ScopedUmask() { ::umask(old_); }

private:
    mode_t old_;
};

}  // namespace

TEST_CASE("fs: a shared file honours the umask, an owner-only one is 0600 under any umask",
          "[util][fs]") {
    sb::test::TempDir dir;
    {
        ScopedUmask mask(022);
        REQUIRE(sb::util::write_file_atomic(dir / "shared", "x").ok());
        REQUIRE(
            sb::util::write_file_atomic(dir / "own", "x", sb::util::FileAccess::kOwnerOnly).ok());
        CHECK(mode_of(dir / "shared") == 0644);
        CHECK(mode_of(dir / "own") == 0600);
        // Replacing a file gives the new mode, not the old file's.
        REQUIRE(sb::util::write_file_atomic(dir / "shared", "y", sb::util::FileAccess::kOwnerOnly)
                    .ok());
        CHECK(mode_of(dir / "shared") == 0600);
    }
    {
        // A narrower umask is not widened (it was: every file was forced to 0644).
        ScopedUmask mask(077);
        REQUIRE(sb::util::write_file_atomic(dir / "narrow", "x").ok());
        CHECK(mode_of(dir / "narrow") == 0600);
        ScopedUmask odd(0277);
        REQUIRE(
            sb::util::write_file_atomic(dir / "odd", "x", sb::util::FileAccess::kOwnerOnly).ok());
        CHECK(mode_of(dir / "odd") == 0600);
    }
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
