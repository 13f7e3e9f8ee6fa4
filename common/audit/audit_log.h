#pragma once

#include <cstdint>
#include <filesystem>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/json.h"
#include "common/util/status.h"

// The coordinator's tamper-evident audit log: append-only JSON lines, one per inbound message
// (accepted or not), per reply that carries data out, and per operator action.
//
// A line is the canonical JSON (common/util/json.h dump) of
//   {"decision", "detail", "hash", "kind", "peer", "prev", "reason", "seq", "sha256", "size",
//   "time",
//    "v"}
//   v        the record format version (kAuditFormatVersion)
//   seq      1, 2, 3, ... without gaps
//   time     UTC, "2026-12-12T21:30:00.123Z"
//   peer     the authenticated name (ZAP User-Id), "unauthenticated" or "operator"
//   kind     the message kind ("publish-commit", "transfer", ...) or the action
//   size     payload bytes, sha256 their SHA-256 (hex)
//   decision "accepted" | "refused" | "sent" | "failed" | "recorded"; reason says why
//   detail   a small object of facts we checked (style, version, ...), never peer free text
//   prev     the previous record's hash (64 zeros for the first record)
//   hash     SHA-256 of the canonical JSON of this record without "hash"
// So editing any field of any line breaks that line's own hash, and removing or reordering
// lines breaks the chain. (An attacker who rewrites the whole tail consistently is caught by
// the receipts (seq + hash) that sites keep: `audit verify --expect SEQ:HASH`.)
//
// Crash safety: a record is written with one write() and fdatasync'ed before append returns.
// A crash mid-append can still leave a torn last line (no trailing newline). That is never
// repaired silently: `audit verify` reports it, and `repair_torn_tail` (run by `coordinator
// serve` at start) moves the torn bytes to a side file and appends an "audit-repair" record.
//
// Several processes may append (the server and operator commands): each append holds an
// exclusive flock on the log and re-reads the tail when another process has written.
namespace sb::audit {

constexpr int kAuditFormatVersion = 1;
constexpr size_t kMaxReasonLength = 400;      // longer reasons are cut, with "..."
constexpr size_t kMaxRecordBytes = 16 << 10;  // a line longer than this is refused as corrupt

// What the caller supplies; seq, time, prev and hash are filled by the log.
struct Entry {
    std::string peer;
    std::string kind;
    uint64_t size = 0;     // payload bytes
    std::string sha256;    // of the payload, hex
    std::string decision;  // see above
    std::string reason;    // empty when accepted
    json::Object detail;   // facts the coordinator checked
};

struct Record {
    Entry entry;
    int64_t seq = 0;
    std::string time;
    std::string prev;
    std::string hash;
};

// What a peer keeps: the record number and its hash.
struct Receipt {
    int64_t seq = 0;
    std::string hash;
    std::string time;  // the record's own "time"
};

struct VerifyReport {
    bool ok = false;
    int64_t records = 0;    // records that verified
    std::string last_hash;  // hash of the last good record
    // When !ok: the first broken record. line is 1-based; seq is what the chain expected there.
    int64_t bad_line = 0;
    int64_t bad_seq = 0;
    std::string problem;
    bool torn_tail = false;   // the only problem is an incomplete last line
    uint64_t good_bytes = 0;  // length of the prefix made of verified lines
    // Lines parsed (up to the first broken one), for reports.
    std::vector<Record> parsed;
};

// Creates an empty log; refuses to overwrite one.
Status create_log(const std::filesystem::path& path);

// Checks every line: canonical JSON with the fields and types above, seq without gaps, prev
// equal to the previous record's hash, hash equal to the record's own. `keep_records` keeps the
// parsed records in the report.
Result<VerifyReport> verify_log(const std::filesystem::path& path, bool keep_records = false);

// If the last line is torn (bytes after the last newline), moves those bytes to
// "<log>.torn-<seq>" beside the log, truncates the log to its last complete line and appends an
// "audit-repair" record saying so. Returns true when it repaired something. Refuses when the
// rest of the log does not verify (a broken chain is for a human to look at).
Result<bool> repair_torn_tail(const std::filesystem::path& path);

// Parses one line (without its newline) into a record and checks its own hash and canonical
// form; does not check the chain.
Result<Record> parse_record(std::string_view line);

// An open log for appending. Thread-safe; safe across processes (flock).
class AuditLog {
public:
    // Opens an existing log (create_log first). Does not verify the whole chain (serve does that
    // once at start with verify_log); it reads the last record to continue the chain and refuses a
    // log whose last line is torn or broken.
    static Result<std::unique_ptr<AuditLog>> open(const std::filesystem::path& path);
    ~AuditLog();
    AuditLog(const AuditLog&) = delete;
    AuditLog& operator=(const AuditLog&) = delete;

    // Appends one record and makes it durable; returns its receipt.
    Result<Receipt> append(const Entry& entry);
    const std::filesystem::path& path() const { return path_; }

private:
    AuditLog(std::filesystem::path path, int fd) : path_(std::move(path)), fd_(fd) {}
    Status refresh_tail_locked();  // re-reads the last record when the file changed under us

    std::filesystem::path path_;
    int fd_ = -1;
    std::mutex mutex_;
    uint64_t known_size_ = UINT64_MAX;  // file size after our last append (or read)
    int64_t last_seq_ = 0;
    std::string last_hash_;
};

// "2026-12-12T21:30:00.123Z" for now.
std::string utc_now();
// A reason cut to kMaxReasonLength.
std::string bounded_reason(std::string_view reason);

}  // namespace sb::audit
