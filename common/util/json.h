#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <variant>
#include <vector>

#include "common/util/status.h"

// A small, strict JSON reader and a canonical writer.
//
// Why our own: manifests, protocol headers and audit records arrive from peers and must be
// checked strictly (duplicate keys refused, depth and size bounded, UTF-8 validated, integers
// exact), and what we sign or hash must serialize the same way every time (sorted keys, no
// whitespace, shortest round-trip numbers).
namespace sb::json {

class Value;
using Array = std::vector<Value>;
using Object = std::map<std::string, Value, std::less<>>;  // sorted: canonical output

enum class Type { kNull, kBool, kInt, kDouble, kString, kArray, kObject };
std::string_view type_name(Type type);

// A JSON value. Integers written without fraction or exponent that fit in int64 stay exact
// (kInt); every other number is a double (kDouble).
class Value {
public:
    Value() = default;           // null
    Value(std::nullptr_t) {}     // NOLINT(google-explicit-constructor)
    Value(bool b) : data_(b) {}  // NOLINT(google-explicit-constructor)
    // Any integer type; unsigned values above INT64_MAX are not representable and wrap.
    template <typename I>
    requires(std::is_integral_v<I> && !std::is_same_v<I, bool>) Value(I v)
        : data_(static_cast<int64_t>(v)) {}               // NOLINT(google-explicit-constructor)
    Value(double v) : data_(v) {}                         // NOLINT(google-explicit-constructor)
    Value(const char* s) : data_(std::string(s)) {}       // NOLINT(google-explicit-constructor)
    Value(std::string s) : data_(std::move(s)) {}         // NOLINT(google-explicit-constructor)
    Value(std::string_view s) : data_(std::string(s)) {}  // NOLINT(google-explicit-constructor)
    Value(Array a) : data_(std::move(a)) {}               // NOLINT(google-explicit-constructor)
    Value(Object o) : data_(std::move(o)) {}              // NOLINT(google-explicit-constructor)

    Type type() const { return static_cast<Type>(data_.index()); }
    bool is_null() const { return type() == Type::kNull; }
    bool is_bool() const { return type() == Type::kBool; }
    bool is_int() const { return type() == Type::kInt; }
    bool is_number() const { return type() == Type::kInt || type() == Type::kDouble; }
    bool is_string() const { return type() == Type::kString; }
    bool is_array() const { return type() == Type::kArray; }
    bool is_object() const { return type() == Type::kObject; }

    // Accessors assume the type was checked (they throw std::bad_variant_access otherwise).
    bool as_bool() const { return std::get<bool>(data_); }
    int64_t as_int() const { return std::get<int64_t>(data_); }
    double as_double() const;  // kInt or kDouble
    const std::string& as_string() const { return std::get<std::string>(data_); }
    const Array& as_array() const { return std::get<Array>(data_); }
    Array& as_array() { return std::get<Array>(data_); }
    const Object& as_object() const { return std::get<Object>(data_); }
    Object& as_object() { return std::get<Object>(data_); }

    // Object member or nullptr (also nullptr when this is not an object).
    const Value* find(std::string_view key) const;
    // Object member, inserting null; turns a null value into an object first.
    Value& operator[](std::string_view key);

    bool operator==(const Value& other) const = default;

private:
    std::variant<std::nullptr_t, bool, int64_t, double, std::string, Array, Object> data_;
};

struct ParseOptions {
    size_t max_bytes = 16u << 20;   // refuse larger inputs outright
    int max_depth = 32;             // nesting of arrays and objects
    size_t max_members = 1u << 20;  // total array elements + object members in the document
};

// Parses exactly one JSON document (surrounding whitespace allowed). Refuses duplicate keys,
// invalid UTF-8, control characters in strings, NaN/Infinity, leading zeros, trailing data.
// Errors say where: "line 3, column 14: duplicate key \"style\"".
Result<Value> parse(std::string_view text, const ParseOptions& options = {});

// Canonical form: keys sorted, no whitespace, integers as integers, doubles in the shortest form
// that reads back to the same double. Non-finite doubles are written as null.
std::string dump(const Value& value);
// Same content, indented by `indent` spaces, for files people read.
std::string dump_pretty(const Value& value, int indent = 2);

// Typed member lookups for schema checks. Errors name the field: "field 'steps' must be an
// integer, got string".
Result<const Value*> member(const Object& object, std::string_view key);
Result<std::string> get_string(const Object& object, std::string_view key,
                               size_t max_length = 4096);
Result<int64_t> get_int(const Object& object, std::string_view key, int64_t min, int64_t max);
Result<double> get_double(const Object& object, std::string_view key);
Result<bool> get_bool(const Object& object, std::string_view key);
Result<const Object*> get_object(const Object& object, std::string_view key);
Result<const Array*> get_array(const Object& object, std::string_view key, size_t max_length);
// Refuses members other than `allowed` (a manifest with extra free-text payload, say).
Status only_keys(const Object& object, std::initializer_list<std::string_view> allowed,
                 std::string_view where);

}  // namespace sb::json
