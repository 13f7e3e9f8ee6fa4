#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace sb {

// What kind of expected failure a Status carries. Callers branch on the code, users read the
// message.
enum class StatusCode {
    kOk,
    kInvalidArgument,   // bad input from a user or a peer (malformed file, hostile message)
    kNotFound,          // a file, style, model or key that does not exist
    kAlreadyExists,     // refusing to overwrite something
    kIoError,           // the operating system said no (disk full, permission, ...)
    kCorrupt,           // stored data fails its own checks (digest, chain, signature)
    kPermissionDenied,  // an authenticated peer asked for something it may not do
    kTimeout,           // an expected wait ran out
    kUnavailable,       // a peer or service cannot be reached right now
    kCancelled,         // the user asked to stop (Ctrl-C)
    kInternal,          // should not happen; still reported, never a crash
};

std::string_view status_code_name(StatusCode code);

// The result of an operation that can fail in an expected way. Cheap when ok.
// The message names the thing, the cause and, where there is one, the way out:
//   "clips/a.bvh:212: expected 69 channel values, found 66 (truncated frame?)".
class [[nodiscard]] Status {
public:
    Status() = default;
    Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

    static Status ok_status() { return {}; }
    static Status invalid_argument(std::string m) {
        return {StatusCode::kInvalidArgument, std::move(m)};
    }
    static Status not_found(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
    static Status already_exists(std::string m) {
        return {StatusCode::kAlreadyExists, std::move(m)};
    }
    static Status io_error(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
    static Status corrupt(std::string m) { return {StatusCode::kCorrupt, std::move(m)}; }
    static Status permission_denied(std::string m) {
        return {StatusCode::kPermissionDenied, std::move(m)};
    }
    static Status timeout(std::string m) { return {StatusCode::kTimeout, std::move(m)}; }
    static Status unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
    static Status cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }
    static Status internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

    bool ok() const { return code_ == StatusCode::kOk; }
    StatusCode code() const { return code_; }
    const std::string& message() const { return message_; }

    // "prefix: message", keeping the code. Used to add the file or field a failure is about.
    Status with_prefix(std::string_view prefix) const;

    // "ok" or "<message>" (the code name is for logs: "invalid_argument: <message>").
    std::string to_string() const;

private:
    StatusCode code_ = StatusCode::kOk;
    std::string message_;
};

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
public:
    Result(T value) : data_(std::move(value)) {}        // NOLINT(google-explicit-constructor)
    Result(Status status) : data_(std::move(status)) {  // NOLINT(google-explicit-constructor)
        if (std::get<Status>(data_).ok()) {
            data_ = Status::internal("Result constructed from an ok Status without a value");
        }
    }

    bool ok() const { return std::holds_alternative<T>(data_); }
    const Status& status() const {
        static const Status kOkStatus;
        return ok() ? kOkStatus : std::get<Status>(data_);
    }

    T& value() & { return std::get<T>(data_); }
    const T& value() const& { return std::get<T>(data_); }
    T&& value() && { return std::get<T>(std::move(data_)); }

    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }
    T& operator*() & { return value(); }
    const T& operator*() const& { return value(); }

private:
    std::variant<T, Status> data_;
};

}  // namespace sb

#define SB_CONCAT_INNER_(a, b) a##b
#define SB_CONCAT_(a, b) SB_CONCAT_INNER_(a, b)

// Returns the Status from the enclosing function when `expr` is not ok.
#define SB_RETURN_IF_ERROR(expr)                 \
    do {                                         \
        ::sb::Status sb_status_ = (expr);        \
        if (!sb_status_.ok()) return sb_status_; \
    } while (false)

// `SB_ASSIGN_OR_RETURN(auto x, make_x());` binds the value or returns the Status.
#define SB_ASSIGN_OR_RETURN(lhs, expr) \
    SB_ASSIGN_OR_RETURN_IMPL_(SB_CONCAT_(sb_result_, __LINE__), lhs, expr)
#define SB_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
    auto tmp = (expr);                            \
    if (!tmp.ok()) return tmp.status();           \
    lhs = std::move(tmp).value()
