#include "common/util/names.h"

#include <cstdio>

namespace sb::util {

bool is_valid_name(std::string_view name) {
    if (name.empty() || name.size() > kMaxNameLength) return false;
    for (size_t i = 0; i < name.size(); ++i) {
        const char c = name[i];
        const bool alnum = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9');
        if (!(alnum || (i > 0 && (c == '_' || c == '-')))) return false;
    }
    return true;
}

Status check_name(std::string_view name, std::string_view what) {
    if (is_valid_name(name)) return {};
    return Status::invalid_argument(std::string(what) + " " + quote_untrusted(name) +
                                    " is not a valid name (1 to 64 of a-z, 0-9, '_' and '-', "
                                    "starting with a letter or digit)");
}

std::string quote_untrusted(std::string_view text, size_t max_length) {
    std::string out = "\"";
    size_t shown = 0;
    for (char c : text) {
        if (shown == max_length) {
            out += "...";
            break;
        }
        const auto u = static_cast<unsigned char>(c);
        if (u >= 0x20 && u < 0x7f && c != '"' && c != '\\') {
            out += c;
        } else {
            char escaped[8];
            std::snprintf(escaped, sizeof(escaped), "\\x%02x", u);
            out += escaped;
        }
        ++shown;
    }
    out += "\"";
    return out;
}

}  // namespace sb::util
