#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "common/util/status.h"

namespace sb::util {

// Incremental SHA-256 (OpenSSL EVP). Not thread-safe; one object per stream.
class Sha256 {
public:
    Sha256();
    ~Sha256();
    Sha256(const Sha256&) = delete;
    Sha256& operator=(const Sha256&) = delete;

    void update(std::span<const uint8_t> bytes);
    void update(std::string_view bytes);
    // The 32-byte digest; the object cannot be updated afterwards.
    std::array<uint8_t, 32> finish();

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

std::array<uint8_t, 32> sha256(std::span<const uint8_t> bytes);
// Lower-case hex of the SHA-256 of `bytes`.
std::string sha256_hex(std::string_view bytes);
std::string sha256_hex(std::span<const uint8_t> bytes);
// Streams a file through SHA-256; lower-case hex.
Result<std::string> sha256_file_hex(const std::filesystem::path& path);

std::string to_hex(std::span<const uint8_t> bytes);
// Refuses odd lengths and non-hex characters.
Result<std::string> from_hex(std::string_view hex);

}  // namespace sb::util
