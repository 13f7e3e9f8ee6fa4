#include "common/util/fs.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <system_error>

namespace sb::util {

namespace {

std::string errno_text() { return std::strerror(errno); }

Status fsync_path(const std::filesystem::path& path, int flags) {
    int fd = ::open(path.c_str(), flags | O_CLOEXEC);
    if (fd < 0) return Status::io_error(path.string() + ": cannot open for fsync: " + errno_text());
    int rc = ::fsync(fd);
    int saved = errno;
    ::close(fd);
    if (rc != 0) {
        return Status::io_error(path.string() + ": fsync failed: " + std::strerror(saved));
    }
    return {};
}

}  // namespace

std::filesystem::path temporary_sibling(const std::filesystem::path& path) {
    static std::atomic<uint64_t> counter{0};
    std::filesystem::path tmp = path;
    tmp += ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
    return tmp;
}

Status write_file_atomic(const std::filesystem::path& path, std::string_view bytes,
                         FileAccess access) {
    std::filesystem::path tmp = temporary_sibling(path);
    const bool owner_only = access == FileAccess::kOwnerOnly;
    // The kernel applies the umask to the mode given here; nothing widens it afterwards.
    int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC,
                    static_cast<mode_t>(owner_only ? 0600 : 0666));
    if (fd < 0) {
        return Status::io_error(tmp.string() + ": cannot create: " + errno_text() +
                                " (is the directory writable?)");
    }
    // An owner-only file is exactly 0600, even under a umask that takes the owner's bits.
    if (owner_only && ::fchmod(fd, 0600) != 0) {
        std::string why = errno_text();
        ::close(fd);
        ::unlink(tmp.c_str());
        return Status::io_error(path.string() + ": cannot set mode 0600: " + why);
    }
    size_t written = 0;
    while (written < bytes.size()) {
        ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
        if (n < 0) {
            if (errno == EINTR) continue;
            std::string why = errno_text();
            ::close(fd);
            ::unlink(tmp.c_str());
            return Status::io_error(path.string() + ": write failed: " + why + " (disk full?)");
        }
        written += static_cast<size_t>(n);
    }
    if (::fsync(fd) != 0) {
        std::string why = errno_text();
        ::close(fd);
        ::unlink(tmp.c_str());
        return Status::io_error(path.string() + ": fsync failed: " + why);
    }
    ::close(fd);
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        std::string why = errno_text();
        ::unlink(tmp.c_str());
        return Status::io_error(path.string() + ": rename failed: " + why);
    }
    std::filesystem::path dir = path.parent_path();
    return fsync_directory(dir.empty() ? std::filesystem::path(".") : dir);
}

Result<std::string> read_file(const std::filesystem::path& path, uint64_t max_bytes) {
    std::error_code ec;
    auto status = std::filesystem::status(path, ec);
    if (ec || !std::filesystem::exists(status)) {
        return Status::not_found(path.string() + ": no such file");
    }
    if (!std::filesystem::is_regular_file(status)) {
        return Status::invalid_argument(path.string() + ": not a regular file");
    }
    uint64_t size = std::filesystem::file_size(path, ec);
    if (ec) return Status::io_error(path.string() + ": cannot read its size: " + ec.message());
    if (size > max_bytes) {
        return Status::invalid_argument(path.string() + ": " + std::to_string(size) +
                                        " bytes is more than the limit of " +
                                        std::to_string(max_bytes));
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::io_error(path.string() + ": cannot open for reading");
    std::string data(size, '\0');
    in.read(data.data(), static_cast<std::streamsize>(size));
    if (static_cast<uint64_t>(in.gcount()) != size) {
        return Status::io_error(path.string() + ": short read (file changed while reading?)");
    }
    return data;
}

Status fsync_directory(const std::filesystem::path& dir) {
    return fsync_path(dir, O_RDONLY | O_DIRECTORY);
}

Status fsync_file(const std::filesystem::path& path) { return fsync_path(path, O_RDONLY); }

Status ensure_directory(const std::filesystem::path& dir) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return Status::io_error(dir.string() + ": cannot create directory: " + ec.message());
    return {};
}

}  // namespace sb::util
