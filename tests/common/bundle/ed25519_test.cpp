#include "common/crypto/ed25519.h"

#include <catch2/catch.hpp>
#include <string>

using namespace sb::bundle;

TEST_CASE("ed25519: a signature verifies for its message and key only", "[bundle][ed25519]") {
    auto pair = ed25519_generate();
    REQUIRE(pair.ok());
    std::string message = "{\"style\":\"walk\"}";
    auto signature = ed25519_sign(pair->secret, message);
    REQUIRE(signature.ok());
    CHECK(ed25519_verify(pair->public_key, message, *signature));

    std::string altered = message;
    altered[3] ^= 1;
    CHECK_FALSE(ed25519_verify(pair->public_key, altered, *signature));

    Ed25519Signature flipped = *signature;
    flipped[10] ^= 0x40;
    CHECK_FALSE(ed25519_verify(pair->public_key, message, flipped));

    auto other = ed25519_generate();
    REQUIRE(other.ok());
    CHECK_FALSE(ed25519_verify(other->public_key, message, *signature));
}

TEST_CASE("ed25519: the public key is derived from the secret key", "[bundle][ed25519]") {
    auto pair = ed25519_generate();
    REQUIRE(pair.ok());
    auto derived = ed25519_public_of(pair->secret);
    REQUIRE(derived.ok());
    CHECK(*derived == pair->public_key);
}

TEST_CASE("ed25519: RFC 8032 test vector 1 (empty message)", "[bundle][ed25519]") {
    // RFC 8032 section 7.1, TEST 1.
    auto hex = [](std::string_view text) {
        std::array<uint8_t, 64> out{};
        for (size_t i = 0; i < text.size() / 2; ++i) {
            out[i] =
                static_cast<uint8_t>(std::stoi(std::string(text.substr(2 * i, 2)), nullptr, 16));
        }
        return out;
    };
    auto secret64 = hex("9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60");
    auto public64 = hex("d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a");
    auto expected =
        hex("e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39"
            "701cf9b46b"
            "d25bf5f0595bbe24655141438e7a100b");
    Ed25519SecretKey secret{};
    Ed25519PublicKey public_key{};
    std::copy_n(secret64.begin(), 32, secret.begin());
    std::copy_n(public64.begin(), 32, public_key.begin());
    auto signature = ed25519_sign(secret, "");
    REQUIRE(signature.ok());
    CHECK(*signature == expected);
    CHECK(ed25519_verify(public_key, "", expected));
}

TEST_CASE("ed25519: a malformed public key verifies nothing and does not fail",
          "[bundle][ed25519]") {
    Ed25519PublicKey garbage{};
    garbage.fill(0xff);
    Ed25519Signature signature{};
    CHECK_FALSE(ed25519_verify(garbage, "message", signature));
}
