#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "common/util/status.h"
#include "coordinator/store/model_store.h"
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

// The one rule of which published versions may be listed and transferred, for `coordinator
// serve`, local `coordinator transfer --store` and bulk `--batch` alike: empty when `style`/
// `version`, published by `site`, may be used; otherwise why not - withdrawn by the operator
// ("withdrawn by the operator at <time>: <reason>"), or its site revoked or no longer on the
// allowlist ("withdrawn: its site 'x' was revoked at <time>"). `sites` null: a bare model store
// without an allowlist (only withdrawals apply).
std::string unavailable_reason(const Withdrawals& withdrawals, const SiteList* sites,
                               const std::string& style, int64_t version, const std::string& site);

// find_model (model_store.h) under that rule, for transfers that read a store directly. With
// `version` 0, the latest version that may be used (a withdrawn latest falls back to the one
// before it); a version that may not be used is NotFound with the reason, as `serve` refuses
// it. The rule's inputs come from the store: withdrawn.json (missing: none) and, when the store
// has an allowlist (sites.json: a coordinator store), each version's publishing site from its
// entry.json (missing or unreadable: the version is not used, since its site cannot be checked).
// Errors: those of find_model, Corrupt / IoError for an unreadable withdrawn.json or sites.json.
Result<StoredModel> find_available_model(const std::filesystem::path& store,
                                         const std::string& style, int64_t version = 0);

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
