#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "common/crypto/ed25519.h"
#include "common/util/status.h"

// Identities of sites, clients and the coordinator: an Ed25519 key that signs (bundles,
// receipts) and a CURVE key (ZeroMQ) that encrypts and authenticates the connection.
//
// Files (JSON, written by `site_trainer keygen` and `coordinator init`):
//   <name>.pub  {"curve_public": Z85 (40 chars), "ed25519_public": hex (64 chars),
//                "format": "stylebridge-public-key", "version": 1}
//   <name>.key  the same public fields plus "curve_secret" (Z85) and "ed25519_secret" (hex of the
//               RFC 8032 32-byte private key), "format": "stylebridge-secret-key"; mode 0600.
// Readers are strict: unknown fields, other versions, wrong lengths and a secret file whose
// public fields do not match its secrets are refused; a secret file readable by group or others
// is refused (as ssh does).
namespace sb::net {

constexpr int kIdentityFormatVersion = 1;
constexpr size_t kCurveKeyZ85Length = 40;  // 32 bytes in Z85

struct PublicIdentity {
    bundle::Ed25519PublicKey signing_key{};  // verifies bundle and receipt signatures
    std::string curve_public;                // Z85, 40 chars: the ZeroMQ CURVE public key

    bool operator==(const PublicIdentity&) const = default;
};

struct SecretIdentity {
    PublicIdentity public_identity;
    bundle::Ed25519SecretKey signing_secret{};
    std::string curve_secret;  // Z85, 40 chars
};

// New random keys (OpenSSL for Ed25519, libzmq/libsodium for CURVE).
Result<SecretIdentity> generate_identity();

// SHA-256 over a domain tag, the Ed25519 public key and the raw CURVE public key, as 16 groups
// of 4 hex digits ("3f2a 9c01 ..."), to be read aloud and compared out of band.
std::string fingerprint(const PublicIdentity& identity);

std::string public_identity_to_json(const PublicIdentity& identity);
std::string secret_identity_to_json(const SecretIdentity& identity);
Result<PublicIdentity> parse_public_identity(std::string_view text);
Result<SecretIdentity> parse_secret_identity(std::string_view text);

// Writes `dir/<stem>.key` (0600) and `dir/<stem>.pub`; refuses to overwrite an existing key.
Status write_identity(const std::filesystem::path& dir, std::string_view stem,
                      const SecretIdentity& identity);
// Reads a public key file; also accepts a secret key file and returns its public part, so
// `--coordinator-key` may name either.
Result<PublicIdentity> read_public_identity(const std::filesystem::path& path);
// Reads a secret key file; refuses one that group or others may read.
Result<SecretIdentity> read_secret_identity(const std::filesystem::path& path);

// CURVE helpers (Z85 text <-> raw 32 bytes).
Result<std::array<uint8_t, 32>> curve_key_bytes(std::string_view z85);
std::string curve_key_z85(const std::array<uint8_t, 32>& raw);

}  // namespace sb::net
