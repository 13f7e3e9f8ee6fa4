#include "examples/viewer/html.h"

#include <algorithm>
#include <map>

namespace sb::viewer {

std::string escape_html(std::string_view text) {
    std::string out;
    out.reserve(text.size());
    for (char c : text) {
        switch (c) {
            case '&':
                out += "&amp;";
                break;
            case '<':
                out += "&lt;";
                break;
            case '>':
                out += "&gt;";
                break;
            case '"':
                out += "&quot;";
                break;
            case '\'':
                out += "&#39;";
                break;
            default:
                out += c;
        }
    }
    return out;
}

std::string json_for_script(const json::Value& value) {
    const std::string text = json::dump(value);
    std::string out;
    out.reserve(text.size());
    for (char c : text) {
        if (c == '<') {
            out += "\\u003c";  // '<' only occurs inside JSON strings
        } else {
            out += c;
        }
    }
    return out;
}

std::string base64(std::span<const unsigned char> bytes) {
    static constexpr char kAlphabet[] =
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    size_t i = 0;
    for (; i + 3 <= bytes.size(); i += 3) {
        const unsigned v =
            (unsigned{bytes[i]} << 16) | (unsigned{bytes[i + 1]} << 8) | bytes[i + 2];
        out += kAlphabet[(v >> 18) & 63];
        out += kAlphabet[(v >> 12) & 63];
        out += kAlphabet[(v >> 6) & 63];
        out += kAlphabet[v & 63];
    }
    if (i < bytes.size()) {
        const bool two = i + 1 < bytes.size();
        const unsigned v = (unsigned{bytes[i]} << 16) | (two ? unsigned{bytes[i + 1]} << 8 : 0u);
        out += kAlphabet[(v >> 18) & 63];
        out += kAlphabet[(v >> 12) & 63];
        out += two ? kAlphabet[(v >> 6) & 63] : '=';
        out += '=';
    }
    return out;
}

Result<std::string> fill_template(std::string_view page,
                                  const std::vector<std::pair<std::string, std::string>>& fields) {
    std::map<std::string, const std::string*, std::less<>> by_name;
    for (const auto& [name, text] : fields) by_name[name] = &text;
    std::map<std::string, bool, std::less<>> used;
    std::string out;
    size_t at = 0;
    while (at < page.size()) {
        const size_t open = page.find('@', at);
        if (open == std::string_view::npos) break;
        const size_t close = page.find('@', open + 1);
        if (close == std::string_view::npos) break;
        const std::string_view name = page.substr(open + 1, close - open - 1);
        const bool is_name = !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
            return (c >= 'A' && c <= 'Z') || c == '_';
        });
        if (!is_name) {  // an '@' of the page itself: keep it, look on from the next one
            out.append(page.substr(at, close - at));
            at = close;
            continue;
        }
        auto it = by_name.find(name);
        if (it == by_name.end()) {
            return Status::invalid_argument("page template: no text for @" + std::string(name) +
                                            "@");
        }
        out.append(page.substr(at, open - at));
        out += *it->second;
        used[it->first] = true;
        at = close + 1;
    }
    out.append(page.substr(std::min(at, page.size())));
    for (const auto& [name, text] : fields) {
        if (!used.count(name)) {
            return Status::invalid_argument("page template: it has no @" + name + "@");
        }
    }
    return out;
}

}  // namespace sb::viewer
