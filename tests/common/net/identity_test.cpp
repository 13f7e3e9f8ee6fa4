#include "common/net/identity.h"

#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "common/util/fs.h"
#include "tests/test_support.h"

using namespace sb;
using namespace sb::net;

TEST_CASE("identity: key files round-trip and the secret file is 0600", "[net][identity]") {
    test::TempDir dir;
    auto identity = generate_identity();
    REQUIRE(identity.ok());
    REQUIRE(write_identity(dir.path(), "site", *identity).ok());

    struct stat info {};
    REQUIRE(::stat((dir / "site.key").c_str(), &info) == 0);
    CHECK((info.st_mode & 0777) == 0600);

    auto secret = read_secret_identity(dir / "site.key");
    REQUIRE(secret.ok());
    CHECK(secret->public_identity == identity->public_identity);
    CHECK(secret->curve_secret == identity->curve_secret);
    CHECK(secret->signing_secret == identity->signing_secret);

    auto pub = read_public_identity(dir / "site.pub");
    REQUIRE(pub.ok());
    CHECK(*pub == identity->public_identity);
    // The secret file also works where a public key is asked for.
    auto pub_from_secret = read_public_identity(dir / "site.key");
    REQUIRE(pub_from_secret.ok());
    CHECK(*pub_from_secret == identity->public_identity);
}

TEST_CASE("identity: keygen refuses to overwrite an existing key", "[net][identity]") {
    test::TempDir dir;
    auto first = generate_identity();
    auto second = generate_identity();
    REQUIRE(first.ok());
    REQUIRE(second.ok());
    REQUIRE(write_identity(dir.path(), "site", *first).ok());
    Status again = write_identity(dir.path(), "site", *second);
    CHECK(again.code() == StatusCode::kAlreadyExists);
    auto kept = read_secret_identity(dir / "site.key");
    REQUIRE(kept.ok());
    CHECK(kept->public_identity == first->public_identity);
}

TEST_CASE("identity: a secret key readable by others is refused with the chmod remedy",
          "[net][identity]") {
    test::TempDir dir;
    auto identity = generate_identity();
    REQUIRE(identity.ok());
    REQUIRE(write_identity(dir.path(), "site", *identity).ok());
    std::filesystem::permissions(dir / "site.key", std::filesystem::perms(0644));
    auto secret = read_secret_identity(dir / "site.key");
    REQUIRE_FALSE(secret.ok());
    CHECK(secret.status().code() == StatusCode::kPermissionDenied);
    CHECK_THAT(secret.status().message(), Catch::Contains("chmod 600"));
}

TEST_CASE("identity: a key file whose public part does not match its secret is refused",
          "[net][identity]") {
    auto a = generate_identity();
    auto b = generate_identity();
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    SecretIdentity mixed = *a;
    mixed.public_identity.signing_key = b->public_identity.signing_key;
    auto parsed = parse_secret_identity(secret_identity_to_json(mixed));
    REQUIRE_FALSE(parsed.ok());
    CHECK_THAT(parsed.status().message(), Catch::Contains("ed25519_public does not belong"));

    mixed = *a;
    mixed.public_identity.curve_public = b->public_identity.curve_public;
    parsed = parse_secret_identity(secret_identity_to_json(mixed));
    REQUIRE_FALSE(parsed.ok());
    CHECK_THAT(parsed.status().message(), Catch::Contains("curve_public does not belong"));
}

TEST_CASE("identity: public key files are read strictly", "[net][identity]") {
    auto identity = generate_identity();
    REQUIRE(identity.ok());
    std::string good = public_identity_to_json(identity->public_identity);
    REQUIRE(parse_public_identity(good).ok());

    auto with_extra = good;
    with_extra.insert(with_extra.find('{') + 1, "\"comment\": \"x\",");
    CHECK_FALSE(parse_public_identity(with_extra).ok());

    auto other_version = good;
    other_version.replace(other_version.find("\"version\": 1"), 12, "\"version\": 2");
    auto parsed = parse_public_identity(other_version);
    REQUIRE_FALSE(parsed.ok());
    CHECK_THAT(parsed.status().message(), Catch::Contains("version 2 is not supported"));

    auto short_key = good;
    short_key.replace(short_key.find(identity->public_identity.curve_public), 40,
                      identity->public_identity.curve_public.substr(0, 35));
    CHECK_FALSE(parse_public_identity(short_key).ok());
}

TEST_CASE("identity: the fingerprint is 16 groups of 4 hex digits and differs between keys",
          "[net][identity]") {
    auto a = generate_identity();
    auto b = generate_identity();
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    std::string fa = fingerprint(a->public_identity);
    CHECK(fa.size() == 16 * 4 + 15);
    CHECK(fa[4] == ' ');
    CHECK(fa == fingerprint(a->public_identity));
    CHECK(fa != fingerprint(b->public_identity));
    // Either key changes the fingerprint.
    PublicIdentity half = a->public_identity;
    half.curve_public = b->public_identity.curve_public;
    CHECK(fingerprint(half) != fa);
}

TEST_CASE("identity: CURVE keys convert between Z85 and raw bytes", "[net][identity]") {
    auto identity = generate_identity();
    REQUIRE(identity.ok());
    auto raw = curve_key_bytes(identity->public_identity.curve_public);
    REQUIRE(raw.ok());
    CHECK(curve_key_z85(*raw) == identity->public_identity.curve_public);
    CHECK_FALSE(curve_key_bytes("too short").ok());
    CHECK_FALSE(curve_key_bytes(std::string(40, '"')).ok());
}
