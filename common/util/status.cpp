#include "common/util/status.h"

namespace sb {

std::string_view status_code_name(StatusCode code) {
    switch (code) {
        case StatusCode::kOk:
            return "ok";
        case StatusCode::kInvalidArgument:
            return "invalid_argument";
        case StatusCode::kNotFound:
            return "not_found";
        case StatusCode::kAlreadyExists:
            return "already_exists";
        case StatusCode::kIoError:
            return "io_error";
        case StatusCode::kCorrupt:
            return "corrupt";
        case StatusCode::kPermissionDenied:
            return "permission_denied";
        case StatusCode::kTimeout:
            return "timeout";
        case StatusCode::kUnavailable:
            return "unavailable";
        case StatusCode::kCancelled:
            return "cancelled";
        case StatusCode::kInternal:
            return "internal";
    }
    return "unknown";
}

Status Status::with_prefix(std::string_view prefix) const {
    if (ok()) return *this;
    std::string m(prefix);
    m += ": ";
    m += message_;
    return {code_, std::move(m)};
}

std::string Status::to_string() const { return ok() ? std::string("ok") : message_; }

}  // namespace sb
