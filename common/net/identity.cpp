#include "common/net/identity.h"

#include <sys/stat.h>
#include <zmq.h>

#include <cstring>

#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"

namespace sb::net {

namespace {

constexpr std::string_view kPublicFormat = "stylebridge-public-key";
constexpr std::string_view kSecretFormat = "stylebridge-secret-key";
constexpr uint64_t kMaxKeyFileBytes = 4096;

Result<std::array<uint8_t, 32>> hex32(const json::Object& object, std::string_view key) {
    SB_ASSIGN_OR_RETURN(std::string text, json::get_string(object, key, 64));
    if (text.size() != 64) {
        return Status::invalid_argument("field '" + std::string(key) +
                                        "' must be 64 hex digits, got " +
                                        std::to_string(text.size()) + " characters");
    }
    Result<std::string> bytes = util::from_hex(text);
    if (!bytes.ok()) return bytes.status().with_prefix("field '" + std::string(key) + "'");
    std::array<uint8_t, 32> out{};
    std::memcpy(out.data(), bytes->data(), out.size());
    return out;
}

Result<std::string> curve_field(const json::Object& object, std::string_view key) {
    SB_ASSIGN_OR_RETURN(std::string text, json::get_string(object, key, kCurveKeyZ85Length));
    Result<std::array<uint8_t, 32>> raw = curve_key_bytes(text);
    if (!raw.ok()) return raw.status().with_prefix("field '" + std::string(key) + "'");
    return text;
}

Status check_header(const json::Object& object, std::string_view format) {
    SB_ASSIGN_OR_RETURN(std::string got_format, json::get_string(object, "format", 64));
    if (got_format != format) {
        return Status::invalid_argument("format is '" + got_format + "', expected '" +
                                        std::string(format) + "'");
    }
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(object, "version", 0, 1 << 20));
    if (version != kIdentityFormatVersion) {
        return Status::invalid_argument("key file version " + std::to_string(version) +
                                        " is not supported (this build reads version " +
                                        std::to_string(kIdentityFormatVersion) + ")");
    }
    return {};
}

Result<json::Object> parse_object(std::string_view text) {
    json::ParseOptions options;
    options.max_bytes = kMaxKeyFileBytes;
    options.max_depth = 2;
    options.max_members = 16;
    SB_ASSIGN_OR_RETURN(json::Value value, json::parse(text, options));
    if (!value.is_object()) return Status::invalid_argument("a key file must be a JSON object");
    return value.as_object();
}

json::Object public_fields(const PublicIdentity& identity) {
    json::Object object;
    object["curve_public"] = identity.curve_public;
    object["ed25519_public"] = util::to_hex(identity.signing_key);
    object["version"] = kIdentityFormatVersion;
    return object;
}

}  // namespace

Result<std::array<uint8_t, 32>> curve_key_bytes(std::string_view z85) {
    if (z85.size() != kCurveKeyZ85Length) {
        return Status::invalid_argument("a CURVE key is 40 Z85 characters, got " +
                                        std::to_string(z85.size()));
    }
    std::string terminated(z85);
    std::array<uint8_t, 32> raw{};
    if (zmq_z85_decode(raw.data(), terminated.c_str()) == nullptr) {
        return Status::invalid_argument("not a valid Z85-encoded CURVE key");
    }
    return raw;
}

std::string curve_key_z85(const std::array<uint8_t, 32>& raw) {
    char text[kCurveKeyZ85Length + 1] = {0};
    zmq_z85_encode(text, raw.data(), raw.size());
    return std::string(text, kCurveKeyZ85Length);
}

Result<SecretIdentity> generate_identity() {
    SecretIdentity identity;
    SB_ASSIGN_OR_RETURN(bundle::Ed25519KeyPair signing, bundle::ed25519_generate());
    identity.signing_secret = signing.secret;
    identity.public_identity.signing_key = signing.public_key;
    char curve_public[kCurveKeyZ85Length + 1] = {0};
    char curve_secret[kCurveKeyZ85Length + 1] = {0};
    if (zmq_curve_keypair(curve_public, curve_secret) != 0) {
        return Status::internal(std::string("libzmq cannot make a CURVE key pair: ") +
                                zmq_strerror(zmq_errno()) + " (is libzmq built with CURVE?)");
    }
    identity.public_identity.curve_public = std::string(curve_public, kCurveKeyZ85Length);
    identity.curve_secret = std::string(curve_secret, kCurveKeyZ85Length);
    return identity;
}

std::string fingerprint(const PublicIdentity& identity) {
    util::Sha256 hash;
    hash.update(std::string_view("stylebridge-key-fingerprint-v1"));
    hash.update(identity.signing_key);
    Result<std::array<uint8_t, 32>> curve = curve_key_bytes(identity.curve_public);
    if (curve.ok()) hash.update(*curve);
    std::string hex = util::to_hex(hash.finish());
    std::string grouped;
    for (size_t i = 0; i < hex.size(); i += 4) {
        if (!grouped.empty()) grouped += ' ';
        grouped += hex.substr(i, 4);
    }
    return grouped;
}

std::string public_identity_to_json(const PublicIdentity& identity) {
    json::Object object = public_fields(identity);
    object["format"] = std::string(kPublicFormat);
    return json::dump_pretty(object) + "\n";
}

std::string secret_identity_to_json(const SecretIdentity& identity) {
    json::Object object = public_fields(identity.public_identity);
    object["format"] = std::string(kSecretFormat);
    object["curve_secret"] = identity.curve_secret;
    object["ed25519_secret"] = util::to_hex(identity.signing_secret);
    return json::dump_pretty(object) + "\n";
}

Result<PublicIdentity> parse_public_identity(std::string_view text) {
    SB_ASSIGN_OR_RETURN(json::Object object, parse_object(text));
    SB_RETURN_IF_ERROR(json::only_keys(
        object, {"curve_public", "ed25519_public", "format", "version"}, "key file"));
    SB_RETURN_IF_ERROR(check_header(object, kPublicFormat));
    PublicIdentity identity;
    SB_ASSIGN_OR_RETURN(identity.signing_key, hex32(object, "ed25519_public"));
    SB_ASSIGN_OR_RETURN(identity.curve_public, curve_field(object, "curve_public"));
    return identity;
}

Result<SecretIdentity> parse_secret_identity(std::string_view text) {
    SB_ASSIGN_OR_RETURN(json::Object object, parse_object(text));
    SB_RETURN_IF_ERROR(json::only_keys(
        object,
        {"curve_public", "curve_secret", "ed25519_public", "ed25519_secret", "format", "version"},
        "key file"));
    SB_RETURN_IF_ERROR(check_header(object, kSecretFormat));
    SecretIdentity identity;
    SB_ASSIGN_OR_RETURN(identity.public_identity.signing_key, hex32(object, "ed25519_public"));
    SB_ASSIGN_OR_RETURN(identity.public_identity.curve_public, curve_field(object, "curve_public"));
    SB_ASSIGN_OR_RETURN(identity.signing_secret, hex32(object, "ed25519_secret"));
    SB_ASSIGN_OR_RETURN(identity.curve_secret, curve_field(object, "curve_secret"));

    SB_ASSIGN_OR_RETURN(bundle::Ed25519PublicKey derived_signing,
                        bundle::ed25519_public_of(identity.signing_secret));
    if (derived_signing != identity.public_identity.signing_key) {
        return Status::invalid_argument(
            "ed25519_public does not belong to ed25519_secret (a damaged or edited key file?)");
    }
    char derived_curve[kCurveKeyZ85Length + 1] = {0};
    if (zmq_curve_public(derived_curve, identity.curve_secret.c_str()) != 0 ||
        identity.public_identity.curve_public != std::string(derived_curve, kCurveKeyZ85Length)) {
        return Status::invalid_argument(
            "curve_public does not belong to curve_secret (a damaged or edited key file?)");
    }
    return identity;
}

Status write_identity(const std::filesystem::path& dir, std::string_view stem,
                      const SecretIdentity& identity) {
    std::filesystem::path key_path = dir / (std::string(stem) + ".key");
    std::filesystem::path pub_path = dir / (std::string(stem) + ".pub");
    for (const auto& path : {key_path, pub_path}) {
        if (std::filesystem::exists(path)) {
            return Status::already_exists(path.string() +
                                          ": already exists; refusing to overwrite a key (move it "
                                          "away first if you really mean to replace it)");
        }
    }
    SB_RETURN_IF_ERROR(util::ensure_directory(dir));
    SB_RETURN_IF_ERROR(util::write_file_atomic(key_path, secret_identity_to_json(identity),
                                               util::FileAccess::kOwnerOnly));
    return util::write_file_atomic(pub_path, public_identity_to_json(identity.public_identity));
}

Result<PublicIdentity> read_public_identity(const std::filesystem::path& path) {
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, kMaxKeyFileBytes));
    Result<PublicIdentity> identity = parse_public_identity(text);
    if (identity.ok()) return identity;
    Result<SecretIdentity> secret = parse_secret_identity(text);
    if (secret.ok()) return secret->public_identity;
    return identity.status().with_prefix(path.string() + ": not a StyleBridge public key file");
}

Result<SecretIdentity> read_secret_identity(const std::filesystem::path& path) {
    struct stat info {};
    if (::stat(path.c_str(), &info) != 0) {
        return Status::not_found(path.string() +
                                 ": no such key file (make one with "
                                 "`site_trainer keygen --out DIR`)");
    }
    if ((info.st_mode & 077) != 0) {
        char mode[8];
        std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(info.st_mode & 07777));
        return Status::permission_denied(path.string() + ": secret key file has mode " + mode +
                                         ", readable by others; run `chmod 600 " + path.string() +
                                         "` (and consider the key compromised)");
    }
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, kMaxKeyFileBytes));
    Result<SecretIdentity> identity = parse_secret_identity(text);
    if (!identity.ok()) {
        return identity.status().with_prefix(path.string() + ": not a StyleBridge secret key file");
    }
    return identity;
}

}  // namespace sb::net
