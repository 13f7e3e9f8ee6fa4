#include "common/audit/audit_log.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <ctime>
#include <fstream>

#include "common/util/digest.h"
#include "common/util/fs.h"

namespace sb::audit {

namespace {

const std::string kZeroHash(64, '0');

std::string errno_text() { return std::strerror(errno); }

bool is_hex64(const std::string& text) {
    if (text.size() != 64) return false;
    for (char c : text) {
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
    }
    return true;
}

bool known_decision(const std::string& decision) {
    return decision == "accepted" || decision == "refused" || decision == "sent" ||
           decision == "failed" || decision == "recorded";
}

json::Object record_object(const Record& record, bool with_hash) {
    json::Object object;
    object["v"] = kAuditFormatVersion;
    object["seq"] = record.seq;
    object["time"] = record.time;
    object["peer"] = record.entry.peer;
    object["kind"] = record.entry.kind;
    object["size"] = static_cast<int64_t>(record.entry.size);
    object["sha256"] = record.entry.sha256;
    object["decision"] = record.entry.decision;
    object["reason"] = record.entry.reason;
    object["detail"] = record.entry.detail;
    object["prev"] = record.prev;
    if (with_hash) object["hash"] = record.hash;
    return object;
}

std::string record_hash(const Record& record) {
    return util::sha256_hex(json::dump(record_object(record, /*with_hash=*/false)));
}

// Holds an exclusive flock for its lifetime.
class FileLock {
public:
    explicit FileLock(int fd) : fd_(fd) { locked_ = ::flock(fd_, LOCK_EX) == 0; }
    ~FileLock() {
        if (locked_) ::flock(fd_, LOCK_UN);
    }
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;
    bool locked() const { return locked_; }

private:
    int fd_;
    bool locked_ = false;
};

Status write_all(int fd, std::string_view bytes) {
    size_t written = 0;
    while (written < bytes.size()) {
        ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
        if (n < 0) {
            if (errno == EINTR) continue;
            return Status::io_error("write failed: " + errno_text() + " (disk full?)");
        }
        written += static_cast<size_t>(n);
    }
    return {};
}

}  // namespace

std::string utc_now() {
    auto now = std::chrono::system_clock::now();
    auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count();
    std::time_t seconds = static_cast<std::time_t>(ms / 1000);
    std::tm tm{};
    ::gmtime_r(&seconds, &tm);
    char text[96];
    std::snprintf(text, sizeof(text), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                  tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                  static_cast<int>(ms % 1000));
    return text;
}

std::string bounded_reason(std::string_view reason) {
    if (reason.size() <= kMaxReasonLength) return std::string(reason);
    // Cut on a UTF-8 character boundary so the record stays valid JSON text.
    size_t cut = kMaxReasonLength;
    while (cut > 0 && (static_cast<unsigned char>(reason[cut]) & 0xC0) == 0x80) --cut;
    return std::string(reason.substr(0, cut)) + "...";
}

Status create_log(const std::filesystem::path& path) {
    int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0) {
        if (errno == EEXIST) {
            return Status::already_exists(path.string() + ": an audit log already exists");
        }
        return Status::io_error(path.string() + ": cannot create the audit log: " + errno_text());
    }
    int rc = ::fsync(fd);
    ::close(fd);
    if (rc != 0) return Status::io_error(path.string() + ": fsync failed: " + errno_text());
    return util::fsync_directory(path.parent_path().empty() ? "." : path.parent_path());
}

Result<Record> parse_record(std::string_view line) {
    if (line.size() > kMaxRecordBytes) {
        return Status::corrupt("record is " + std::to_string(line.size()) +
                               " bytes, more than the limit of " + std::to_string(kMaxRecordBytes));
    }
    json::ParseOptions options;
    options.max_bytes = kMaxRecordBytes;
    options.max_depth = 4;
    options.max_members = 512;
    Result<json::Value> value = json::parse(line, options);
    if (!value.ok()) return Status::corrupt("not valid JSON: " + value.status().message());
    if (!value->is_object()) return Status::corrupt("not a JSON object");
    const json::Object& object = value->as_object();
    auto fail = [](const Status& s) { return Status::corrupt(s.message()); };
    Status keys = json::only_keys(object,
                                  {"decision", "detail", "hash", "kind", "peer", "prev", "reason",
                                   "seq", "sha256", "size", "time", "v"},
                                  "record");
    if (!keys.ok()) return fail(keys);

    Record record;
    Result<int64_t> version = json::get_int(object, "v", 0, INT32_MAX);
    if (!version.ok()) return fail(version.status());
    if (*version != kAuditFormatVersion) {
        return Status::corrupt("record format version " + std::to_string(*version) +
                               " is not supported (this build reads " +
                               std::to_string(kAuditFormatVersion) + ")");
    }
    Result<int64_t> seq = json::get_int(object, "seq", 1, INT64_MAX);
    if (!seq.ok()) return fail(seq.status());
    record.seq = *seq;
    struct StringField {
        const char* key;
        std::string* out;
        size_t max;
    };
    StringField strings[] = {
        {"time", &record.time, 32},
        {"peer", &record.entry.peer, 128},
        {"kind", &record.entry.kind, 64},
        {"sha256", &record.entry.sha256, 64},
        {"decision", &record.entry.decision, 16},
        {"reason", &record.entry.reason, kMaxReasonLength + 3},
        {"prev", &record.prev, 64},
        {"hash", &record.hash, 64},
    };
    for (const StringField& field : strings) {
        Result<std::string> text = json::get_string(object, field.key, field.max);
        if (!text.ok()) return fail(text.status());
        *field.out = *text;
    }
    Result<int64_t> size = json::get_int(object, "size", 0, INT64_MAX);
    if (!size.ok()) return fail(size.status());
    record.entry.size = static_cast<uint64_t>(*size);
    Result<const json::Object*> detail = json::get_object(object, "detail");
    if (!detail.ok()) return fail(detail.status());
    record.entry.detail = **detail;

    if (!known_decision(record.entry.decision)) {
        return Status::corrupt("unknown decision '" + record.entry.decision + "'");
    }
    if (!is_hex64(record.entry.sha256)) return Status::corrupt("sha256 is not 64 hex digits");
    if (!is_hex64(record.prev)) return Status::corrupt("prev is not 64 hex digits");
    if (!is_hex64(record.hash)) return Status::corrupt("hash is not 64 hex digits");
    if (json::dump(*value) != line) {
        return Status::corrupt("not in canonical form (edited by hand?)");
    }
    if (record_hash(record) != record.hash) {
        return Status::corrupt("hash does not match the record's content (record edited?)");
    }
    return record;
}

Result<VerifyReport> verify_log(const std::filesystem::path& path, bool keep_records) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        return Status::not_found(path.string() +
                                 ": no audit log (is --store a store made by `coordinator init`?)");
    }
    VerifyReport report;
    std::string previous_hash = kZeroHash;
    int64_t line_number = 0;
    std::string line;
    bool line_too_long = false;
    std::vector<char> buffer(1 << 20);
    auto fail = [&](std::string problem) {
        report.ok = false;
        report.bad_line = line_number;
        report.bad_seq = report.records + 1;
        report.problem = std::move(problem);
    };
    // Checks one complete line; false stops the scan.
    auto check_line = [&]() -> bool {
        ++line_number;
        if (line_too_long) {
            fail("line is longer than " + std::to_string(kMaxRecordBytes) + " bytes");
            return false;
        }
        Result<Record> record = parse_record(line);
        if (!record.ok()) {
            fail(record.status().message());
            return false;
        }
        if (record->seq != report.records + 1) {
            fail("seq is " + std::to_string(record->seq) + ", expected " +
                 std::to_string(report.records + 1) + " (a record removed, duplicated or moved?)");
            return false;
        }
        if (record->prev != previous_hash) {
            fail("prev does not match the hash of record " + std::to_string(report.records) +
                 " (a record before it edited, removed or moved?)");
            return false;
        }
        previous_hash = record->hash;
        ++report.records;
        report.good_bytes += line.size() + 1;
        if (keep_records) report.parsed.push_back(std::move(*record));
        return true;
    };
    while (in) {
        in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
        size_t got = static_cast<size_t>(in.gcount());
        for (size_t i = 0; i < got; ++i) {
            char c = buffer[i];
            if (c == '\n') {
                if (!check_line()) {
                    report.last_hash = previous_hash;
                    return report;
                }
                line.clear();
                line_too_long = false;
            } else if (line.size() <= kMaxRecordBytes) {
                line.push_back(c);
            } else {
                line_too_long = true;
            }
        }
    }
    report.last_hash = previous_hash;
    if (!line.empty() || line_too_long) {
        ++line_number;
        report.ok = false;
        report.torn_tail = true;
        report.bad_line = line_number;
        report.bad_seq = report.records + 1;
        report.problem = "incomplete last record (" + std::to_string(line.size()) +
                         " bytes without a newline: a crash mid-append?); `coordinator audit "
                         "repair` or the next `coordinator serve` moves it aside and records an "
                         "audit-repair record";
        return report;
    }
    report.ok = true;
    return report;
}

Result<bool> repair_torn_tail(const std::filesystem::path& path) {
    SB_ASSIGN_OR_RETURN(VerifyReport report, verify_log(path));
    if (report.ok) return false;
    if (!report.torn_tail) {
        return Status::corrupt(path.string() + ": line " + std::to_string(report.bad_line) +
                               " (seq " + std::to_string(report.bad_seq) + "): " + report.problem +
                               "; not repairing a broken chain: investigate first");
    }
    int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
    if (fd < 0) return Status::io_error(path.string() + ": cannot open: " + errno_text());
    std::string torn;
    {
        FileLock lock(fd);
        struct stat info {};
        if (!lock.locked() || ::fstat(fd, &info) != 0) {
            ::close(fd);
            return Status::io_error(path.string() + ": cannot lock: " + errno_text());
        }
        uint64_t size = static_cast<uint64_t>(info.st_size);
        if (size < report.good_bytes || size - report.good_bytes > kMaxRecordBytes + 1) {
            ::close(fd);
            return Status::io_error(path.string() + ": changed while being repaired; try again");
        }
        torn.resize(size - report.good_bytes);
        ssize_t n = ::pread(fd, torn.data(), torn.size(), static_cast<off_t>(report.good_bytes));
        if (n != static_cast<ssize_t>(torn.size())) {
            ::close(fd);
            return Status::io_error(path.string() + ": cannot read the torn record");
        }
        std::filesystem::path side = path;
        side += ".torn-" + std::to_string(report.bad_seq);
        Status saved = util::write_file_atomic(side, torn);
        if (!saved.ok()) {
            ::close(fd);
            return saved;
        }
        if (::ftruncate(fd, static_cast<off_t>(report.good_bytes)) != 0 || ::fsync(fd) != 0) {
            std::string why = errno_text();
            ::close(fd);
            return Status::io_error(path.string() + ": cannot truncate the torn record: " + why);
        }
    }
    ::close(fd);
    SB_ASSIGN_OR_RETURN(std::unique_ptr<AuditLog> log, AuditLog::open(path));
    Entry entry;
    entry.peer = "coordinator";
    entry.kind = "audit-repair";
    entry.size = torn.size();
    entry.sha256 = util::sha256_hex(torn);
    entry.decision = "recorded";
    std::string side_name = path.filename().string() + ".torn-" + std::to_string(report.bad_seq);
    entry.reason = "torn last record of " + std::to_string(torn.size()) +
                   " bytes (a crash mid-append) removed from the log; its bytes are kept in " +
                   side_name;
    entry.detail["torn_file"] = side_name;
    entry.detail["torn_line"] = report.bad_line;
    SB_ASSIGN_OR_RETURN(Receipt receipt, log->append(entry));
    (void)receipt;
    return true;
}

Result<std::unique_ptr<AuditLog>> AuditLog::open(const std::filesystem::path& path) {
    int fd = ::open(path.c_str(), O_RDWR | O_APPEND | O_CLOEXEC);
    if (fd < 0) {
        if (errno == ENOENT) {
            return Status::not_found(path.string() +
                                     ": no audit log (run `coordinator init --store DIR` first)");
        }
        return Status::io_error(path.string() + ": cannot open the audit log: " + errno_text());
    }
    std::unique_ptr<AuditLog> log(new AuditLog(path, fd));
    std::lock_guard guard(log->mutex_);
    FileLock lock(fd);
    if (!lock.locked()) return Status::io_error(path.string() + ": cannot lock: " + errno_text());
    SB_RETURN_IF_ERROR(log->refresh_tail_locked());
    return log;
}

AuditLog::~AuditLog() {
    if (fd_ >= 0) ::close(fd_);
}

Status AuditLog::refresh_tail_locked() {
    struct stat info {};
    if (::fstat(fd_, &info) != 0) return Status::io_error(path_.string() + ": " + errno_text());
    uint64_t size = static_cast<uint64_t>(info.st_size);
    if (size == known_size_) return {};
    if (size == 0) {
        last_seq_ = 0;
        last_hash_ = kZeroHash;
        known_size_ = 0;
        return {};
    }
    uint64_t window = std::min<uint64_t>(size, kMaxRecordBytes + 2);
    std::string tail(window, '\0');
    if (::pread(fd_, tail.data(), window, static_cast<off_t>(size - window)) !=
        static_cast<ssize_t>(window)) {
        return Status::io_error(path_.string() + ": cannot read the last record: " + errno_text());
    }
    if (tail.back() != '\n') {
        return Status::corrupt(path_.string() +
                               ": the last record is torn (a crash mid-append?); run `coordinator "
                               "audit repair --store DIR` or start `coordinator serve`, which "
                               "repair it and record that they did");
    }
    size_t start = tail.rfind('\n', tail.size() - 2);
    if (start == std::string::npos) {
        if (window != size) {
            return Status::corrupt(path_.string() + ": the last record is longer than " +
                                   std::to_string(kMaxRecordBytes) + " bytes");
        }
        start = 0;
    } else {
        start += 1;
    }
    std::string_view line(tail.data() + start, tail.size() - start - 1);
    Result<Record> record = parse_record(line);
    if (!record.ok()) {
        return Status::corrupt(path_.string() + ": the last record is broken: " +
                               record.status().message() + " (run `coordinator audit verify`)");
    }
    last_seq_ = record->seq;
    last_hash_ = record->hash;
    known_size_ = size;
    return {};
}

Result<Receipt> AuditLog::append(const Entry& entry) {
    std::lock_guard guard(mutex_);
    FileLock lock(fd_);
    if (!lock.locked()) return Status::io_error(path_.string() + ": cannot lock: " + errno_text());
    SB_RETURN_IF_ERROR(refresh_tail_locked());

    Record record;
    record.entry = entry;
    record.entry.reason = bounded_reason(entry.reason);
    if (record.entry.sha256.empty()) record.entry.sha256 = util::sha256_hex(std::string_view());
    record.seq = last_seq_ + 1;
    record.time = utc_now();
    record.prev = last_hash_;
    record.hash = record_hash(record);
    std::string line = json::dump(record_object(record, /*with_hash=*/true));
    if (line.size() > kMaxRecordBytes) {
        return Status::internal("audit record of " + std::to_string(line.size()) +
                                " bytes is over the limit (detail too large)");
    }
    line.push_back('\n');
    Status written = write_all(fd_, line);
    if (written.ok() && ::fdatasync(fd_) != 0) {
        written = Status::io_error("fdatasync failed: " + errno_text());
    }
    if (!written.ok()) {
        // Leave no torn record behind if we can help it.
        if (::ftruncate(fd_, static_cast<off_t>(known_size_)) != 0) known_size_ = UINT64_MAX;
        return written.with_prefix(path_.string());
    }
    known_size_ += line.size();
    last_seq_ = record.seq;
    last_hash_ = record.hash;
    return Receipt{record.seq, record.hash, record.time};
}

}  // namespace sb::audit
