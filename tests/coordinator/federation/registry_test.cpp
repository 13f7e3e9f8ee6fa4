// The registry's publishing side and the upload staging area, on real files.
#include "coordinator/store/registry.h"

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "common/util/digest.h"
#include "common/util/fs.h"
#include "coordinator/store/uploads.h"
#include "tests/test_support.h"

using namespace sb;
using namespace sb::coord;

namespace {

std::filesystem::path make_bundle_dir(const std::filesystem::path& dir, const std::string& tag) {
    REQUIRE(util::ensure_directory(dir).ok());
    for (const char* name : {"manifest.json", "manifest.sig", "weights.safetensors"}) {
        std::ofstream(dir / name) << tag << name;
    }
    return dir;
}

RegistryEntry entry_for(const std::string& style, const std::string& site) {
    RegistryEntry e;
    e.style = style;
    e.site = site;
    e.manifest_sha256 = std::string(64, 'a');
    e.weights_sha256 = std::string(64, 'b');
    e.weights_bytes = 10;
    e.published_at = 1;
    e.accepted_at = "2026-12-12T00:00:00.000Z";
    e.upload = std::string(32, 'c');
    return e;
}

}  // namespace

TEST_CASE("registry: versions of a style count up and each appears complete",
          "[coordinator][registry]") {
    test::TempDir dir;
    auto models = dir / "models";
    REQUIRE(util::ensure_directory(models).ok());
    REQUIRE(util::ensure_directory(dir / "uploads").ok());
    Registry registry(models);

    auto first = registry.publish(entry_for("walk", "clinic-a"),
                                  make_bundle_dir(dir / "uploads" / "u1", "one"));
    REQUIRE(first.ok());
    CHECK(first->version == 1);
    auto second = registry.publish(entry_for("walk", "clinic-a"),
                                   make_bundle_dir(dir / "uploads" / "u2", "two"));
    REQUIRE(second.ok());
    CHECK(second->version == 2);
    auto other = registry.publish(entry_for("run", "clinic-b"),
                                  make_bundle_dir(dir / "uploads" / "u3", "three"));
    REQUIRE(other.ok());
    CHECK(other->version == 1);

    // The staged directory moved (nothing left behind), the files arrived with entry.json.
    CHECK_FALSE(std::filesystem::exists(dir / "uploads" / "u2"));
    auto weights = util::read_file(models / "walk" / "2" / "weights.safetensors", 100);
    REQUIRE(weights.ok());
    CHECK(*weights == "twoweights.safetensors");
    CHECK(std::filesystem::exists(models / "walk" / "2" / "entry.json"));

    auto scanned = registry.scan();
    REQUIRE(scanned.ok());
    REQUIRE(scanned->size() == 3);
    CHECK((*scanned)[0].style == "run");
    CHECK((*scanned)[1].style == "walk");
    CHECK((*scanned)[1].version == 1);
    CHECK((*scanned)[2].version == 2);
    CHECK((*scanned)[2].site == "clinic-a");
}

TEST_CASE("registry: staging leftovers and foreign names are not models",
          "[coordinator][registry]") {
    test::TempDir dir;
    auto models = dir / "models";
    REQUIRE(util::ensure_directory(models / "walk" / ".staging-3").ok());
    REQUIRE(util::ensure_directory(models / "walk" / "01").ok());
    REQUIRE(util::ensure_directory(models / ".tmp").ok());
    REQUIRE(util::ensure_directory(models / "Bad Name" / "1").ok());
    Registry registry(models);
    auto scanned = registry.scan();
    REQUIRE(scanned.ok());
    CHECK(scanned->empty());
    // The next version is 1: "01" is not a version.
    REQUIRE(util::ensure_directory(dir / "u").ok());
    auto published =
        registry.publish(entry_for("walk", "clinic-a"), make_bundle_dir(dir / "u" / "x", "x"));
    REQUIRE(published.ok());
    CHECK(published->version == 1);
}

TEST_CASE("registry: a version directory without a valid entry is reported",
          "[coordinator][registry]") {
    test::TempDir dir;
    auto models = dir / "models";
    REQUIRE(util::ensure_directory(models / "walk" / "1").ok());
    Registry registry(models);
    auto scanned = registry.scan();
    REQUIRE_FALSE(scanned.ok());
    CHECK_THAT(scanned.status().message(), Catch::Contains("entry.json"));
}

TEST_CASE("registry: version names", "[coordinator][registry]") {
    CHECK(parse_version_name("1") == 1);
    CHECK(parse_version_name("42") == 42);
    CHECK_FALSE(parse_version_name("0").has_value());
    CHECK_FALSE(parse_version_name("01").has_value());
    CHECK_FALSE(parse_version_name("-1").has_value());
    CHECK_FALSE(parse_version_name(".staging").has_value());
    CHECK_FALSE(parse_version_name("").has_value());
}

TEST_CASE("uploads: chunks at the staged end are written, others are refused or acknowledged",
          "[coordinator][uploads]") {
    test::TempDir dir;
    UploadArea area(dir.path());
    std::string manifest = "{\"style\":\"walk\"}";
    std::string signature(64, 's');
    std::string weights(1000, 'w');
    std::string stream = manifest + signature + weights;
    net::PublishBeginRequest begin;
    begin.style = "walk";
    begin.manifest_bytes = manifest.size();
    begin.weights_bytes = weights.size();
    begin.sha256 = util::sha256_hex(stream);

    auto started = area.begin("clinic-a", begin);
    REQUIRE(started.ok());
    CHECK(started->received == 0);
    CHECK(started->total == stream.size());

    // A chunk that straddles the manifest, the signature and the weights.
    auto first =
        area.write_chunk("clinic-a", {started->upload, 0}, std::string_view(stream).substr(0, 100));
    REQUIRE(first.ok());
    CHECK(first->received == 100);
    // The same chunk again is acknowledged (a resend after a reconnect).
    auto again =
        area.write_chunk("clinic-a", {started->upload, 0}, std::string_view(stream).substr(0, 100));
    REQUIRE(again.ok());
    CHECK(again->received == 100);
    // A gap is refused and names where to continue.
    auto gap = area.write_chunk("clinic-a", {started->upload, 200}, "x");
    REQUIRE_FALSE(gap.ok());
    CHECK_THAT(gap.status().message(), Catch::Contains("continue at 100"));
    // Another peer cannot touch it.
    auto stolen = area.write_chunk("clinic-b", {started->upload, 100}, "x");
    REQUIRE_FALSE(stolen.ok());
    // Past the declared total is refused.
    auto past =
        area.write_chunk("clinic-a", {started->upload, 100}, std::string(stream.size(), 'x'));
    REQUIRE_FALSE(past.ok());

    // Beginning again (a restart) resumes where the bytes end.
    auto resumed = area.begin("clinic-a", begin);
    REQUIRE(resumed.ok());
    CHECK(resumed->upload == started->upload);
    CHECK(resumed->received == 100);

    auto early = area.finish("clinic-a", started->upload);
    REQUIRE_FALSE(early.ok());
    CHECK_THAT(early.status().message(), Catch::Contains("incomplete"));

    REQUIRE(
        area.write_chunk("clinic-a", {started->upload, 100}, std::string_view(stream).substr(100))
            .ok());
    auto done = area.finish("clinic-a", started->upload);
    REQUIRE(done.ok());
    CHECK(*util::read_file(done->bundle_dir / "manifest.json", 1000) == manifest);
    CHECK(*util::read_file(done->bundle_dir / "manifest.sig", 1000) == signature);
    CHECK(*util::read_file(done->bundle_dir / "weights.safetensors", 2000) == weights);
}

TEST_CASE("uploads: staged bytes that do not match the declared digest are discarded",
          "[coordinator][uploads]") {
    test::TempDir dir;
    UploadArea area(dir.path());
    std::string stream(64 + 10 + 20, 'x');
    net::PublishBeginRequest begin;
    begin.style = "walk";
    begin.manifest_bytes = 10;
    begin.weights_bytes = 20;
    begin.sha256 = util::sha256_hex(stream);
    auto started = area.begin("clinic-a", begin);
    REQUIRE(started.ok());
    std::string damaged = stream;
    damaged[50] = 'y';
    REQUIRE(area.write_chunk("clinic-a", {started->upload, 0}, damaged).ok());
    auto done = area.finish("clinic-a", started->upload);
    REQUIRE_FALSE(done.ok());
    CHECK_THAT(done.status().message(), Catch::Contains("publish again"));
    CHECK_FALSE(std::filesystem::exists(dir / started->upload));
}

TEST_CASE("uploads: a peer's new upload replaces its unfinished one", "[coordinator][uploads]") {
    test::TempDir dir;
    UploadArea area(dir.path());
    net::PublishBeginRequest a;
    a.style = "walk";
    a.manifest_bytes = 10;
    a.weights_bytes = 20;
    a.sha256 = std::string(64, '1');
    net::PublishBeginRequest b = a;
    b.sha256 = std::string(64, '2');
    auto first = area.begin("clinic-a", a);
    auto other_peer = area.begin("clinic-b", a);
    auto second = area.begin("clinic-a", b);
    REQUIRE(first.ok());
    REQUIRE(other_peer.ok());
    REQUIRE(second.ok());
    CHECK_FALSE(std::filesystem::exists(dir / first->upload));
    CHECK(std::filesystem::exists(dir / second->upload));
    CHECK(std::filesystem::exists(dir / other_peer->upload));
}
