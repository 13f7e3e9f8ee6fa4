#pragma once

#include <array>
#include <cstdint>
#include <string_view>

#include "common/util/status.h"

// Ed25519 signatures (OpenSSL 3). What a site signs its bundles with and what the coordinator
// checks them against. Keys travel as raw 32-byte values (the RFC 8032 encodings); OpenSSL 3.0's
// Ed25519 is one-shot: EVP_DigestSign over the whole message with a NULL digest.
namespace sb::bundle {

using Ed25519PublicKey = std::array<uint8_t, 32>;
using Ed25519SecretKey = std::array<uint8_t, 32>;  // the RFC 8032 private key (seed)
using Ed25519Signature = std::array<uint8_t, 64>;

struct Ed25519KeyPair {
    Ed25519SecretKey secret{};
    Ed25519PublicKey public_key{};
};

// A fresh key pair from the operating system's randomness.
Result<Ed25519KeyPair> ed25519_generate();
// The public key that belongs to `secret` (to check a key file is consistent).
Result<Ed25519PublicKey> ed25519_public_of(const Ed25519SecretKey& secret);
Result<Ed25519Signature> ed25519_sign(const Ed25519SecretKey& secret, std::string_view message);
// True only when `signature` is a valid signature of exactly `message` by `public_key`.
// A malformed public key is simply "not valid", never an error: peers choose these bytes.
bool ed25519_verify(const Ed25519PublicKey& public_key, std::string_view message,
                    const Ed25519Signature& signature);

}  // namespace sb::bundle
