#include "common/crypto/ed25519.h"

#include <openssl/err.h>
#include <openssl/evp.h>

#include <memory>
#include <string>

namespace sb::bundle {

namespace {

struct PkeyDeleter {
    void operator()(EVP_PKEY* key) const { EVP_PKEY_free(key); }
};
struct MdCtxDeleter {
    void operator()(EVP_MD_CTX* ctx) const { EVP_MD_CTX_free(ctx); }
};
struct PkeyCtxDeleter {
    void operator()(EVP_PKEY_CTX* ctx) const { EVP_PKEY_CTX_free(ctx); }
};
using PkeyPtr = std::unique_ptr<EVP_PKEY, PkeyDeleter>;
using MdCtxPtr = std::unique_ptr<EVP_MD_CTX, MdCtxDeleter>;

std::string openssl_error(std::string_view what) {
    unsigned long code = ERR_get_error();
    char text[256] = {0};
    if (code != 0) ERR_error_string_n(code, text, sizeof(text));
    ERR_clear_error();
    return "OpenSSL: " + std::string(what) + (code != 0 ? std::string(": ") + text : "");
}

PkeyPtr secret_key_object(const Ed25519SecretKey& secret) {
    return PkeyPtr(
        EVP_PKEY_new_raw_private_key(EVP_PKEY_ED25519, nullptr, secret.data(), secret.size()));
}

}  // namespace

Result<Ed25519KeyPair> ed25519_generate() {
    std::unique_ptr<EVP_PKEY_CTX, PkeyCtxDeleter> ctx(
        EVP_PKEY_CTX_new_id(EVP_PKEY_ED25519, nullptr));
    if (!ctx || EVP_PKEY_keygen_init(ctx.get()) != 1) {
        return Status::internal(openssl_error("cannot start Ed25519 key generation"));
    }
    EVP_PKEY* raw = nullptr;
    if (EVP_PKEY_keygen(ctx.get(), &raw) != 1) {
        return Status::internal(openssl_error("Ed25519 key generation failed"));
    }
    PkeyPtr key(raw);
    Ed25519KeyPair pair;
    size_t secret_len = pair.secret.size();
    size_t public_len = pair.public_key.size();
    if (EVP_PKEY_get_raw_private_key(key.get(), pair.secret.data(), &secret_len) != 1 ||
        EVP_PKEY_get_raw_public_key(key.get(), pair.public_key.data(), &public_len) != 1 ||
        secret_len != pair.secret.size() || public_len != pair.public_key.size()) {
        return Status::internal(openssl_error("cannot export the Ed25519 key"));
    }
    return pair;
}

Result<Ed25519PublicKey> ed25519_public_of(const Ed25519SecretKey& secret) {
    PkeyPtr key = secret_key_object(secret);
    if (!key) return Status::invalid_argument(openssl_error("not an Ed25519 secret key"));
    Ed25519PublicKey public_key{};
    size_t len = public_key.size();
    if (EVP_PKEY_get_raw_public_key(key.get(), public_key.data(), &len) != 1 ||
        len != public_key.size()) {
        return Status::internal(openssl_error("cannot derive the Ed25519 public key"));
    }
    return public_key;
}

Result<Ed25519Signature> ed25519_sign(const Ed25519SecretKey& secret, std::string_view message) {
    PkeyPtr key = secret_key_object(secret);
    if (!key) return Status::invalid_argument(openssl_error("not an Ed25519 secret key"));
    MdCtxPtr ctx(EVP_MD_CTX_new());
    if (!ctx || EVP_DigestSignInit(ctx.get(), nullptr, nullptr, nullptr, key.get()) != 1) {
        return Status::internal(openssl_error("cannot start signing"));
    }
    Ed25519Signature signature{};
    size_t len = signature.size();
    if (EVP_DigestSign(ctx.get(), signature.data(), &len,
                       reinterpret_cast<const unsigned char*>(message.data()),
                       message.size()) != 1 ||
        len != signature.size()) {
        return Status::internal(openssl_error("signing failed"));
    }
    return signature;
}

bool ed25519_verify(const Ed25519PublicKey& public_key, std::string_view message,
                    const Ed25519Signature& signature) {
    PkeyPtr key(EVP_PKEY_new_raw_public_key(EVP_PKEY_ED25519, nullptr, public_key.data(),
                                            public_key.size()));
    if (!key) {
        ERR_clear_error();
        return false;
    }
    MdCtxPtr ctx(EVP_MD_CTX_new());
    if (!ctx || EVP_DigestVerifyInit(ctx.get(), nullptr, nullptr, nullptr, key.get()) != 1) {
        ERR_clear_error();
        return false;
    }
    int rc =
        EVP_DigestVerify(ctx.get(), signature.data(), signature.size(),
                         reinterpret_cast<const unsigned char*>(message.data()), message.size());
    ERR_clear_error();
    return rc == 1;
}

}  // namespace sb::bundle
