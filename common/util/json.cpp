#include "common/util/json.h"

#include <charconv>
#include <cmath>
#include <cstring>

#include "common/util/utf8.h"

namespace sb::util {

size_t utf8_sequence_length(std::string_view text, size_t pos) {
    if (pos >= text.size()) return 0;
    auto byte = [&](size_t i) { return static_cast<unsigned char>(text[pos + i]); };
    unsigned char b0 = byte(0);
    if (b0 < 0x80) return 1;
    size_t remaining = text.size() - pos;
    auto cont = [&](size_t i) { return i < remaining && (byte(i) & 0xC0) == 0x80; };
    if (b0 >= 0xC2 && b0 <= 0xDF) return cont(1) ? 2 : 0;
    if (b0 >= 0xE0 && b0 <= 0xEF) {
        if (!cont(1) || !cont(2)) return 0;
        if (b0 == 0xE0 && byte(1) < 0xA0) return 0;   // overlong
        if (b0 == 0xED && byte(1) >= 0xA0) return 0;  // surrogate
        return 3;
    }
    if (b0 >= 0xF0 && b0 <= 0xF4) {
        if (!cont(1) || !cont(2) || !cont(3)) return 0;
        if (b0 == 0xF0 && byte(1) < 0x90) return 0;   // overlong
        if (b0 == 0xF4 && byte(1) >= 0x90) return 0;  // above U+10FFFF
        return 4;
    }
    return 0;
}

}  // namespace sb::util

namespace sb::json {

std::string_view type_name(Type type) {
    switch (type) {
        case Type::kNull:
            return "null";
        case Type::kBool:
            return "boolean";
        case Type::kInt:
            return "integer";
        case Type::kDouble:
            return "number";
        case Type::kString:
            return "string";
        case Type::kArray:
            return "array";
        case Type::kObject:
            return "object";
    }
    return "unknown";
}

double Value::as_double() const {
    if (is_int()) return static_cast<double>(as_int());
    return std::get<double>(data_);
}

const Value* Value::find(std::string_view key) const {
    if (!is_object()) return nullptr;
    const Object& object = as_object();
    auto it = object.find(key);
    return it == object.end() ? nullptr : &it->second;
}

Value& Value::operator[](std::string_view key) {
    if (is_null()) data_ = Object{};
    Object& object = as_object();
    auto it = object.find(key);
    if (it == object.end()) it = object.emplace(std::string(key), Value{}).first;
    return it->second;
}

// ---- parsing ---------------------------------------------------------------------------------
namespace {

class Parser {
public:
    Parser(std::string_view text, const ParseOptions& options) : text_(text), options_(options) {}

    Result<Value> parse_document() {
        skip_whitespace();
        Value value;
        SB_RETURN_IF_ERROR(parse_value(value, 0));
        skip_whitespace();
        if (pos_ != text_.size()) return error("unexpected data after the JSON value");
        return value;
    }

private:
    Status error(std::string_view what) const {
        size_t line = 1;
        size_t column = 1;
        for (size_t i = 0; i < pos_ && i < text_.size(); ++i) {
            if (text_[i] == '\n') {
                ++line;
                column = 1;
            } else {
                ++column;
            }
        }
        return Status::invalid_argument("line " + std::to_string(line) + ", column " +
                                        std::to_string(column) + ": " + std::string(what));
    }

    bool at_end() const { return pos_ >= text_.size(); }
    char peek() const { return text_[pos_]; }

    void skip_whitespace() {
        while (!at_end()) {
            char c = peek();
            if (c != ' ' && c != '\t' && c != '\n' && c != '\r') break;
            ++pos_;
        }
    }

    Status count_member() {
        if (++members_ > options_.max_members) return error("too many array elements or members");
        return {};
    }

    Status parse_value(Value& out, int depth) {
        if (at_end()) return error("unexpected end of input, expected a value");
        switch (peek()) {
            case '{':
                return parse_object(out, depth + 1);
            case '[':
                return parse_array(out, depth + 1);
            case '"': {
                std::string s;
                SB_RETURN_IF_ERROR(parse_string(s));
                out = Value(std::move(s));
                return {};
            }
            case 't':
                return parse_literal("true", Value(true), out);
            case 'f':
                return parse_literal("false", Value(false), out);
            case 'n':
                return parse_literal("null", Value(nullptr), out);
            default:
                return parse_number(out);
        }
    }

    Status parse_literal(std::string_view word, Value value, Value& out) {
        if (text_.substr(pos_, word.size()) != word) return error("invalid literal");
        pos_ += word.size();
        out = std::move(value);
        return {};
    }

    Status parse_object(Value& out, int depth) {
        if (depth > options_.max_depth) return error("nesting deeper than the limit");
        ++pos_;  // '{'
        Object object;
        skip_whitespace();
        if (!at_end() && peek() == '}') {
            ++pos_;
            out = Value(std::move(object));
            return {};
        }
        while (true) {
            skip_whitespace();
            if (at_end() || peek() != '"') return error("expected a string key");
            size_t key_pos = pos_;
            std::string key;
            SB_RETURN_IF_ERROR(parse_string(key));
            skip_whitespace();
            if (at_end() || peek() != ':') return error("expected ':' after a key");
            ++pos_;
            skip_whitespace();
            Value member_value;
            SB_RETURN_IF_ERROR(parse_value(member_value, depth));
            SB_RETURN_IF_ERROR(count_member());
            if (object.contains(key)) {
                pos_ = key_pos;
                return error("duplicate key \"" + key + "\"");
            }
            object.emplace(std::move(key), std::move(member_value));
            skip_whitespace();
            if (at_end()) return error("unexpected end of input inside an object");
            if (peek() == ',') {
                ++pos_;
                continue;
            }
            if (peek() == '}') {
                ++pos_;
                break;
            }
            return error("expected ',' or '}' in an object");
        }
        out = Value(std::move(object));
        return {};
    }

    Status parse_array(Value& out, int depth) {
        if (depth > options_.max_depth) return error("nesting deeper than the limit");
        ++pos_;  // '['
        Array array;
        skip_whitespace();
        if (!at_end() && peek() == ']') {
            ++pos_;
            out = Value(std::move(array));
            return {};
        }
        while (true) {
            skip_whitespace();
            Value element;
            SB_RETURN_IF_ERROR(parse_value(element, depth));
            SB_RETURN_IF_ERROR(count_member());
            array.push_back(std::move(element));
            skip_whitespace();
            if (at_end()) return error("unexpected end of input inside an array");
            if (peek() == ',') {
                ++pos_;
                continue;
            }
            if (peek() == ']') {
                ++pos_;
                break;
            }
            return error("expected ',' or ']' in an array");
        }
        out = Value(std::move(array));
        return {};
    }

    static void append_utf8(std::string& s, uint32_t cp) {
        if (cp < 0x80) {
            s += static_cast<char>(cp);
        } else if (cp < 0x800) {
            s += static_cast<char>(0xC0 | (cp >> 6));
            s += static_cast<char>(0x80 | (cp & 0x3F));
        } else if (cp < 0x10000) {
            s += static_cast<char>(0xE0 | (cp >> 12));
            s += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
            s += static_cast<char>(0x80 | (cp & 0x3F));
        } else {
            s += static_cast<char>(0xF0 | (cp >> 18));
            s += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
            s += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
            s += static_cast<char>(0x80 | (cp & 0x3F));
        }
    }

    Status parse_hex4(uint32_t& out) {
        if (pos_ + 4 > text_.size()) return error("truncated \\u escape");
        out = 0;
        for (int i = 0; i < 4; ++i) {
            char c = text_[pos_++];
            out <<= 4;
            if (c >= '0' && c <= '9') {
                out |= static_cast<uint32_t>(c - '0');
            } else if (c >= 'a' && c <= 'f') {
                out |= static_cast<uint32_t>(c - 'a' + 10);
            } else if (c >= 'A' && c <= 'F') {
                out |= static_cast<uint32_t>(c - 'A' + 10);
            } else {
                return error("invalid hex digit in \\u escape");
            }
        }
        return {};
    }

    size_t utf8_sequence_length() const { return util::utf8_sequence_length(text_, pos_); }

    Status parse_string(std::string& out) {
        ++pos_;  // opening quote
        while (true) {
            if (at_end()) return error("unterminated string");
            char c = peek();
            if (c == '"') {
                ++pos_;
                return {};
            }
            auto uc = static_cast<unsigned char>(c);
            if (uc < 0x20) return error("control character in a string (escape it)");
            if (c == '\\') {
                ++pos_;
                if (at_end()) return error("unterminated escape");
                char e = text_[pos_++];
                switch (e) {
                    case '"':
                        out += '"';
                        break;
                    case '\\':
                        out += '\\';
                        break;
                    case '/':
                        out += '/';
                        break;
                    case 'b':
                        out += '\b';
                        break;
                    case 'f':
                        out += '\f';
                        break;
                    case 'n':
                        out += '\n';
                        break;
                    case 'r':
                        out += '\r';
                        break;
                    case 't':
                        out += '\t';
                        break;
                    case 'u': {
                        uint32_t cp = 0;
                        SB_RETURN_IF_ERROR(parse_hex4(cp));
                        if (cp >= 0xD800 && cp <= 0xDBFF) {
                            if (text_.substr(pos_, 2) != "\\u") return error("lone high surrogate");
                            pos_ += 2;
                            uint32_t low = 0;
                            SB_RETURN_IF_ERROR(parse_hex4(low));
                            if (low < 0xDC00 || low > 0xDFFF) return error("invalid low surrogate");
                            cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00);
                        } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
                            return error("lone low surrogate");
                        }
                        append_utf8(out, cp);
                        break;
                    }
                    default:
                        return error("invalid escape");
                }
                continue;
            }
            if (uc < 0x80) {
                out += c;
                ++pos_;
                continue;
            }
            size_t n = utf8_sequence_length();
            if (n == 0) return error("invalid UTF-8 in a string");
            out.append(text_.substr(pos_, n));
            pos_ += n;
        }
    }

    Status parse_number(Value& out) {
        size_t start = pos_;
        auto digit = [&] { return !at_end() && peek() >= '0' && peek() <= '9'; };
        if (!at_end() && peek() == '-') ++pos_;
        if (!digit()) return error("invalid value");
        if (peek() == '0') {
            ++pos_;
            if (digit()) return error("leading zeros are not allowed");
        } else {
            while (digit()) ++pos_;
        }
        bool integral = true;
        if (!at_end() && peek() == '.') {
            integral = false;
            ++pos_;
            if (!digit()) return error("expected digits after '.'");
            while (digit()) ++pos_;
        }
        if (!at_end() && (peek() == 'e' || peek() == 'E')) {
            integral = false;
            ++pos_;
            if (!at_end() && (peek() == '+' || peek() == '-')) ++pos_;
            if (!digit()) return error("expected digits in the exponent");
            while (digit()) ++pos_;
        }
        const char* first = text_.data() + start;
        const char* last = text_.data() + pos_;
        if (integral) {
            int64_t v = 0;
            auto [ptr, ec] = std::from_chars(first, last, v);
            if (ec == std::errc() && ptr == last) {
                out = Value(v);
                return {};
            }
        }
        double d = 0;
        auto [ptr, ec] = std::from_chars(first, last, d);
        if (ec != std::errc() || ptr != last || !std::isfinite(d)) {
            pos_ = start;
            return error("number out of range");
        }
        out = Value(d);
        return {};
    }

    std::string_view text_;
    const ParseOptions& options_;
    size_t pos_ = 0;
    size_t members_ = 0;
};

// ---- writing ---------------------------------------------------------------------------------
// Every byte that is not part of a well-formed UTF-8 sequence is written as U+FFFD, so dump()
// always writes valid UTF-8 (RFC 8259 section 8.1) whatever bytes a string holds (a peer's, a
// file's).
void write_string(std::string& out, const std::string& s) {
    out += '"';
    for (size_t i = 0; i < s.size(); ++i) {
        char c = s[i];
        auto uc = static_cast<unsigned char>(c);
        if (uc >= 0x80) {
            size_t n = util::utf8_sequence_length(s, i);
            if (n == 0) {
                out += "\xEF\xBF\xBD";
            } else {
                out.append(s, i, n);
                i += n - 1;
            }
            continue;
        }
        switch (c) {
            case '"':
                out += "\\\"";
                break;
            case '\\':
                out += "\\\\";
                break;
            case '\n':
                out += "\\n";
                break;
            case '\r':
                out += "\\r";
                break;
            case '\t':
                out += "\\t";
                break;
            case '\b':
                out += "\\b";
                break;
            case '\f':
                out += "\\f";
                break;
            default:
                if (uc < 0x20) {
                    static const char* kHex = "0123456789abcdef";
                    out += "\\u00";
                    out += kHex[uc >> 4];
                    out += kHex[uc & 0xF];
                } else {
                    out += c;
                }
        }
    }
    out += '"';
}

void write_double(std::string& out, double d) {
    if (!std::isfinite(d)) {
        out += "null";
        return;
    }
    char buf[64];
    auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), d);
    std::string_view s(buf, static_cast<size_t>(ptr - buf));
    out += s;
    // Keep doubles recognisable as doubles when they read back ("1" would become an integer).
    if (s.find_first_of(".eE") == std::string_view::npos && s != "inf" && s != "nan") out += ".0";
}

void write_value(std::string& out, const Value& v, int indent, int level) {
    auto newline = [&](int lvl) {
        if (indent <= 0) return;
        out += '\n';
        out.append(static_cast<size_t>(indent * lvl), ' ');
    };
    switch (v.type()) {
        case Type::kNull:
            out += "null";
            break;
        case Type::kBool:
            out += v.as_bool() ? "true" : "false";
            break;
        case Type::kInt:
            out += std::to_string(v.as_int());
            break;
        case Type::kDouble:
            write_double(out, v.as_double());
            break;
        case Type::kString:
            write_string(out, v.as_string());
            break;
        case Type::kArray: {
            const Array& a = v.as_array();
            out += '[';
            bool scalar_only = true;
            for (const Value& e : a) scalar_only = scalar_only && !e.is_array() && !e.is_object();
            for (size_t i = 0; i < a.size(); ++i) {
                if (i > 0) out += indent > 0 && scalar_only ? ", " : ",";
                if (!scalar_only) newline(level + 1);
                write_value(out, a[i], indent, level + 1);
            }
            if (!scalar_only && !a.empty()) newline(level);
            out += ']';
            break;
        }
        case Type::kObject: {
            const Object& o = v.as_object();
            out += '{';
            bool first = true;
            for (const auto& [key, member_value] : o) {
                if (!first) out += ',';
                first = false;
                newline(level + 1);
                write_string(out, key);
                out += indent > 0 ? ": " : ":";
                write_value(out, member_value, indent, level + 1);
            }
            if (!o.empty()) newline(level);
            out += '}';
            break;
        }
    }
}

}  // namespace

Result<Value> parse(std::string_view text, const ParseOptions& options) {
    if (text.size() > options.max_bytes) {
        return Status::invalid_argument("JSON document of " + std::to_string(text.size()) +
                                        " bytes exceeds the limit of " +
                                        std::to_string(options.max_bytes));
    }
    return Parser(text, options).parse_document();
}

std::string dump(const Value& value) {
    std::string out;
    write_value(out, value, 0, 0);
    return out;
}

std::string dump_pretty(const Value& value, int indent) {
    std::string out;
    write_value(out, value, indent, 0);
    out += '\n';
    return out;
}

// ---- typed lookups ---------------------------------------------------------------------------
namespace {
Status wrong_type(std::string_view key, std::string_view expected, const Value& v) {
    return Status::invalid_argument("field '" + std::string(key) + "' must be " +
                                    std::string(expected) + ", got " +
                                    std::string(type_name(v.type())));
}
}  // namespace

Result<const Value*> member(const Object& object, std::string_view key) {
    auto it = object.find(key);
    if (it == object.end()) {
        return Status::invalid_argument("missing field '" + std::string(key) + "'");
    }
    return &it->second;
}

Result<std::string> get_string(const Object& object, std::string_view key, size_t max_length) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_string()) return wrong_type(key, "a string", *v);
    if (v->as_string().size() > max_length) {
        return Status::invalid_argument("field '" + std::string(key) + "' is longer than " +
                                        std::to_string(max_length) + " bytes");
    }
    return v->as_string();
}

Result<int64_t> get_int(const Object& object, std::string_view key, int64_t min, int64_t max) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_int()) return wrong_type(key, "an integer", *v);
    int64_t i = v->as_int();
    if (i < min || i > max) {
        return Status::invalid_argument("field '" + std::string(key) + "' = " + std::to_string(i) +
                                        " is outside [" + std::to_string(min) + ", " +
                                        std::to_string(max) + "]");
    }
    return i;
}

Result<double> get_double(const Object& object, std::string_view key) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_number()) return wrong_type(key, "a number", *v);
    return v->as_double();
}

Result<bool> get_bool(const Object& object, std::string_view key) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_bool()) return wrong_type(key, "a boolean", *v);
    return v->as_bool();
}

Result<const Object*> get_object(const Object& object, std::string_view key) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_object()) return wrong_type(key, "an object", *v);
    return &v->as_object();
}

Result<const Array*> get_array(const Object& object, std::string_view key, size_t max_length) {
    SB_ASSIGN_OR_RETURN(const Value* v, member(object, key));
    if (!v->is_array()) return wrong_type(key, "an array", *v);
    if (v->as_array().size() > max_length) {
        return Status::invalid_argument("field '" + std::string(key) + "' has more than " +
                                        std::to_string(max_length) + " elements");
    }
    return &v->as_array();
}

Status only_keys(const Object& object, std::initializer_list<std::string_view> allowed,
                 std::string_view where) {
    for (const auto& [key, value] : object) {
        bool known = false;
        for (std::string_view a : allowed) known = known || key == a;
        if (!known) {
            return Status::invalid_argument(std::string(where) + ": unexpected field '" + key +
                                            "'");
        }
    }
    return {};
}

}  // namespace sb::json
