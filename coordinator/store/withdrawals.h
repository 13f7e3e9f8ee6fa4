#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/util/status.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"

// Model versions the operator withdrew (store/withdrawn.json), and the file lock that keeps
// concurrent operator commands from losing each other's read-modify-write of a store file.
//
// withdrawn.json: {"format": "stylebridge-withdrawals", "version": 1, "withdrawn": [
//   {"style", "version", "reason", "time"}]}
// A withdrawn version stays on disk (its number is never given again) but is absent from
// listings and its transfers are refused with the reason. A missing file means none.
namespace sb::coord {

constexpr size_t kMaxWithdrawReason = 200;

struct Withdrawal {
    std::string style;
    int64_t version = 0;
    std::string reason;  // the operator's, printable and at most kMaxWithdrawReason bytes
    std::string time;    // UTC
};

struct Withdrawals {
    std::vector<Withdrawal> withdrawn;
    const Withdrawal* find(const std::string& style, int64_t version) const;
};

std::filesystem::path withdrawals_path(const StorePaths& store);
// Reads withdrawn.json; a missing file is an empty list.
Result<Withdrawals> read_withdrawals(const std::filesystem::path& path);
Status write_withdrawals(const std::filesystem::path& path, const Withdrawals& withdrawals);

// Withdraws `style`/`version` (which must be in the registry and not withdrawn yet), under the
// store's operator lock, and records it in the audit log ("models-withdraw").
Result<Withdrawal> withdraw_model(const StorePaths& store, const std::string& style,
                                  int64_t version, const std::string& reason);

// An exclusive flock on `<path>.lock`, held while it lives: operator commands that rewrite a
// store file (sites.json, styles.json, withdrawn.json) take it around their read-modify-write.
class FileLock {
public:
    static Result<FileLock> acquire(const std::filesystem::path& path);
    FileLock(FileLock&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
    FileLock& operator=(FileLock&&) = delete;
    FileLock(const FileLock&) = delete;
    ~FileLock();

private:
    explicit FileLock(int fd) : fd_(fd) {}
    int fd_ = -1;
};

extern template class ReloadingFile<Withdrawals>;

}  // namespace sb::coord
