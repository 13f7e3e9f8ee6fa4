#include "coordinator/store/withdrawals.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "common/audit/audit_log.h"
#include "common/net/protocol.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/names.h"
#include "coordinator/store/registry.h"

namespace sb::coord {

namespace {

constexpr std::string_view kWithdrawalsFormat = "stylebridge-withdrawals";

}  // namespace

const Withdrawal* Withdrawals::find(const std::string& style, int64_t version) const {
    for (const Withdrawal& w : withdrawn) {
        if (w.style == style && w.version == version) return &w;
    }
    return nullptr;
}

std::filesystem::path withdrawals_path(const StorePaths& store) {
    return store.root / "withdrawn.json";
}

Result<Withdrawals> read_withdrawals(const std::filesystem::path& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) return Withdrawals{};
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, 16u << 20));
    Result<json::Value> value = json::parse(text);
    if (!value.ok()) return value.status().with_prefix(path.string());
    if (!value->is_object()) return Status::corrupt(path.string() + ": must be a JSON object");
    const json::Object& o = value->as_object();
    SB_RETURN_IF_ERROR(json::only_keys(o, {"format", "version", "withdrawn"}, path.string()));
    Result<std::string> format = json::get_string(o, "format", 64);
    if (!format.ok() || *format != kWithdrawalsFormat) {
        return Status::corrupt(path.string() + ": not a stylebridge-withdrawals file");
    }
    Result<int64_t> version = json::get_int(o, "version", 0, 1 << 20);
    if (!version.ok() || *version != kStoreFormatVersion) {
        return Status::corrupt(path.string() + ": unsupported version (this build reads 1)");
    }
    SB_ASSIGN_OR_RETURN(const json::Array* items, json::get_array(o, "withdrawn", 1 << 20));
    Withdrawals out;
    for (size_t i = 0; i < items->size(); ++i) {
        const std::string where = path.string() + ": withdrawn[" + std::to_string(i) + "]";
        const json::Value& item = (*items)[i];
        if (!item.is_object()) return Status::corrupt(where + ": must be an object");
        const json::Object& e = item.as_object();
        Status keys = json::only_keys(e, {"style", "version", "reason", "time"}, "entry");
        if (!keys.ok()) return Status::corrupt(where + ": " + keys.message());
        Withdrawal w;
        Result<std::string> style = json::get_string(e, "style", net::kMaxNameLength);
        Result<int64_t> number = json::get_int(e, "version", 1, INT64_MAX);
        Result<std::string> reason = json::get_string(e, "reason", kMaxWithdrawReason);
        Result<std::string> time = json::get_string(e, "time", 32);
        for (const Status& s : {style.status(), number.status(), reason.status(), time.status()}) {
            if (!s.ok()) return Status::corrupt(where + ": " + s.message());
        }
        w.style = *style;
        w.version = *number;
        w.reason = *reason;
        w.time = *time;
        out.withdrawn.push_back(std::move(w));
    }
    return out;
}

Status write_withdrawals(const std::filesystem::path& path, const Withdrawals& withdrawals) {
    json::Array items;
    for (const Withdrawal& w : withdrawals.withdrawn) {
        json::Object e;
        e["style"] = w.style;
        e["version"] = w.version;
        e["reason"] = w.reason;
        e["time"] = w.time;
        items.emplace_back(std::move(e));
    }
    json::Object o;
    o["format"] = std::string(kWithdrawalsFormat);
    o["version"] = kStoreFormatVersion;
    o["withdrawn"] = std::move(items);
    return util::write_file_atomic(path, json::dump_pretty(o));
}

Result<Withdrawal> withdraw_model(const StorePaths& store, const std::string& style,
                                  int64_t version, const std::string& reason) {
    SB_RETURN_IF_ERROR(util::check_name(style, "--style"));
    std::string why = net::safe_message(reason, kMaxWithdrawReason);
    if (why.empty())
        return Status::invalid_argument("--reason must say why (it is shown to clients)");
    const std::filesystem::path path = withdrawals_path(store);
    SB_ASSIGN_OR_RETURN(FileLock lock, FileLock::acquire(path));
    SB_ASSIGN_OR_RETURN(std::vector<RegistryEntry> entries, Registry(store.models()).scan());
    bool exists = false;
    for (const RegistryEntry& e : entries)
        exists = exists || (e.style == style && e.version == version);
    if (!exists) {
        return Status::not_found("no model " + style + "/" + std::to_string(version) +
                                 " in the registry (see `coordinator models`)");
    }
    SB_ASSIGN_OR_RETURN(Withdrawals withdrawals, read_withdrawals(path));
    if (const Withdrawal* done = withdrawals.find(style, version)) {
        return Status::already_exists(style + "/" + std::to_string(version) +
                                      " was already withdrawn at " + done->time + ": " +
                                      done->reason);
    }
    Withdrawal w{style, version, why, audit::utc_now()};
    json::Object detail;
    detail["style"] = style;
    detail["version"] = version;
    // Recorded first: a withdrawal the log does not show does not happen.
    SB_RETURN_IF_ERROR(record_operator_action(store, "models-withdraw", why, detail));
    withdrawals.withdrawn.push_back(w);
    SB_RETURN_IF_ERROR(write_withdrawals(path, withdrawals));
    return w;
}

std::string unavailable_reason(const Withdrawals& withdrawals, const SiteList* sites,
                               const std::string& style, int64_t version, const std::string& site) {
    if (const Withdrawal* w = withdrawals.find(style, version)) {
        return "withdrawn by the operator at " + w->time + ": " + w->reason;
    }
    if (sites == nullptr) return "";
    const SiteEntry* entry = sites->find_name(site);
    if (entry == nullptr || entry->revoked) {
        return "withdrawn: its site '" + site + "' was revoked" +
               (entry != nullptr ? " at " + entry->revoked_at
                                 : std::string(" (not on the allowlist)"));
    }
    return "";
}

namespace {

// Why `model` may not be used, from the store's files ("" when it may).
Result<std::string> stored_model_unavailable(const StoredModel& model,
                                             const Withdrawals& withdrawals,
                                             const std::optional<SiteList>& sites) {
    std::string site;
    if (sites) {
        const std::filesystem::path entry_path = model.dir / "entry.json";
        Result<std::string> text = util::read_file(entry_path, 1 << 16);
        Result<RegistryEntry> entry =
            text.ok() ? entry_from_json(*text) : Result<RegistryEntry>(text.status());
        if (!entry.ok()) {
            return "its registry entry is unreadable, so its site cannot be checked (" +
                   entry.status().message() + ")";
        }
        site = entry->site;
    }
    return unavailable_reason(withdrawals, sites ? &*sites : nullptr, model.style, model.version,
                              site);
}

std::string model_name(const std::string& style, int64_t version) {
    return "model " + style + "/" + std::to_string(version);
}

}  // namespace

Result<StoredModel> find_available_model(const std::filesystem::path& store,
                                         const std::string& style, int64_t version) {
    SB_ASSIGN_OR_RETURN(StoredModel latest, find_model(store, style, version));
    const StorePaths paths{store};
    SB_ASSIGN_OR_RETURN(Withdrawals withdrawals, read_withdrawals(withdrawals_path(paths)));
    std::optional<SiteList> sites;
    std::error_code ec;
    if (std::filesystem::exists(paths.sites(), ec)) {
        SB_ASSIGN_OR_RETURN(sites, read_site_list(paths.sites()));
    }
    SB_ASSIGN_OR_RETURN(std::string reason, stored_model_unavailable(latest, withdrawals, sites));
    if (reason.empty()) return latest;
    if (version != 0) {
        return Status::not_found(model_name(style, version) + " is " +
                                 (reason.rfind("withdrawn", 0) == 0 ? "" : "unavailable: ") +
                                 reason);
    }
    // The latest may not be used: the one before it, and so on.
    SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, scan_versions(latest.dir.parent_path()));
    std::string skipped = "v" + std::to_string(latest.version) + ": " + reason;
    for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
        if (*it >= latest.version) continue;
        const StoredModel candidate{latest.style, *it,
                                    latest.dir.parent_path() / std::to_string(*it)};
        SB_ASSIGN_OR_RETURN(std::string why,
                            stored_model_unavailable(candidate, withdrawals, sites));
        if (why.empty()) return candidate;
        if (skipped.size() < 600) skipped += "; v" + std::to_string(*it) + ": " + why;
    }
    return Status::not_found("no version of style '" + style + "' in store " + store.string() +
                             " may be used: " + skipped);
}

Result<FileLock> FileLock::acquire(const std::filesystem::path& path) {
    const std::string lock_path = path.string() + ".lock";
    int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
        return Status::io_error(lock_path + ": cannot open: " + std::strerror(errno));
    }
    while (::flock(fd, LOCK_EX) != 0) {
        if (errno == EINTR) continue;
        Status failed = Status::io_error(lock_path + ": cannot lock: " + std::strerror(errno));
        ::close(fd);
        return failed;
    }
    return FileLock(fd);
}

FileLock::~FileLock() {
    if (fd_ >= 0) ::close(fd_);
}

}  // namespace sb::coord
