#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "common/util/status.h"

namespace sb::util {

// Who may read a file the project writes. Decided per kind of file where it is written.
enum class FileAccess {
    // What the umask allows (mode 0666 & ~umask, as any program's new file): what is meant to be
    // shared or published - model bundles, registry entries, public keys, configuration.
    kUmask,
    // The owner alone (mode 0600, whatever the umask): secrets (keys, the DP noise seed) and
    // private data - training checkpoints, motions (restyled outputs, samples, reconstructions).
    kOwnerOnly,
};

// Writes `bytes` to `path` so that a crash at any moment leaves either the old file or the new
// one, never a mix: write to a temporary file in the same directory, fsync it, rename it over
// `path`, fsync the directory. The new file's mode follows `access`, whatever the old one's was.
Status write_file_atomic(const std::filesystem::path& path, std::string_view bytes,
                         FileAccess access = FileAccess::kUmask);

// Reads a whole file, refusing files larger than `max_bytes` before reading them.
Result<std::string> read_file(const std::filesystem::path& path, uint64_t max_bytes);

// fsync of a directory, so that a rename or a new entry in it survives a crash.
Status fsync_directory(const std::filesystem::path& dir);
// fsync of a regular file's contents.
Status fsync_file(const std::filesystem::path& path);

// Creates `dir` and its parents when missing.
Status ensure_directory(const std::filesystem::path& dir);

// A unique name for a temporary sibling of `path`: "<path>.tmp.<pid>.<counter>".
std::filesystem::path temporary_sibling(const std::filesystem::path& path);

}  // namespace sb::util
