#include "common/io/safetensors.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>

#include "common/util/json.h"

namespace sb::bundle {

static_assert(std::endian::native == std::endian::little,
              "safetensors data is little-endian; this code copies tensor bytes as they are");

namespace {

constexpr std::string_view kMetadataKey = "__metadata__";

struct DTypeEntry {
    DType dtype;
    std::string_view name;
    size_t size;
};
constexpr std::array<DTypeEntry, 10> kDTypes = {{
    {DType::kBool, "BOOL", 1},
    {DType::kU8, "U8", 1},
    {DType::kI8, "I8", 1},
    {DType::kI16, "I16", 2},
    {DType::kI32, "I32", 4},
    {DType::kI64, "I64", 8},
    {DType::kF16, "F16", 2},
    {DType::kBF16, "BF16", 2},
    {DType::kF32, "F32", 4},
    {DType::kF64, "F64", 8},
}};

Status corrupt(const std::string& message) { return Status::corrupt("safetensors: " + message); }

bool valid_name(std::string_view name, size_t max_bytes) {
    if (name.empty() || name.size() > max_bytes || name == kMetadataKey) return false;
    return std::all_of(name.begin(), name.end(), [](char c) {
        return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
               c == '_' || c == '.' || c == '-';
    });
}

// Product of `shape` times `element_size`, or nullopt on a negative dimension or overflow.
std::optional<uint64_t> byte_count(const std::vector<int64_t>& shape, size_t element_size) {
    uint64_t count = element_size;
    for (int64_t dim : shape) {
        if (dim < 0) return std::nullopt;
        if (__builtin_mul_overflow(count, static_cast<uint64_t>(dim), &count)) return std::nullopt;
    }
    return count;
}

std::string shape_text(const std::vector<int64_t>& shape) {
    std::string s = "[";
    for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
    return s + "]";
}

Result<TensorInfo> parse_entry(const std::string& name, const json::Value& entry,
                               const SafetensorsLimits& limits) {
    std::string where = "tensor '" + name + "'";
    if (!entry.is_object()) return corrupt(where + ": entry must be an object");
    const json::Object& object = entry.as_object();
    if (Status s = json::only_keys(object, {"dtype", "shape", "data_offsets"}, where); !s.ok()) {
        return corrupt(s.message());
    }
    TensorInfo info;
    info.name = name;

    auto dtype_text = json::get_string(object, "dtype", 16);
    if (!dtype_text.ok()) return corrupt(where + ": " + dtype_text.status().message());
    auto dtype = dtype_from_name(*dtype_text);
    if (!dtype) return corrupt(where + ": unknown dtype '" + *dtype_text + "'");
    info.dtype = *dtype;

    auto shape = json::get_array(object, "shape", limits.max_rank);
    if (!shape.ok()) return corrupt(where + ": " + shape.status().message());
    for (const json::Value& dim : **shape) {
        if (!dim.is_int() || dim.as_int() < 0) {
            return corrupt(where + ": shape entries must be non-negative integers");
        }
        info.shape.push_back(dim.as_int());
    }

    auto offsets = json::get_array(object, "data_offsets", 2);
    if (!offsets.ok()) return corrupt(where + ": " + offsets.status().message());
    const json::Array& pair = **offsets;
    if (pair.size() != 2 || !pair[0].is_int() || !pair[1].is_int() || pair[0].as_int() < 0 ||
        pair[1].as_int() < pair[0].as_int()) {
        return corrupt(where + ": data_offsets must be two integers 0 <= begin <= end");
    }
    info.begin = static_cast<uint64_t>(pair[0].as_int());
    info.end = static_cast<uint64_t>(pair[1].as_int());

    auto expected = byte_count(info.shape, dtype_size(info.dtype));
    if (!expected || *expected != info.byte_size()) {
        return corrupt(where + ": shape " + shape_text(info.shape) + " of " +
                       std::string(dtype_name(info.dtype)) + " does not match its " +
                       std::to_string(info.byte_size()) + " bytes of data");
    }
    return info;
}

}  // namespace

std::string_view dtype_name(DType dtype) {
    for (const DTypeEntry& e : kDTypes) {
        if (e.dtype == dtype) return e.name;
    }
    return "?";
}

std::optional<DType> dtype_from_name(std::string_view name) {
    for (const DTypeEntry& e : kDTypes) {
        if (e.name == name) return e.dtype;
    }
    return std::nullopt;
}

size_t dtype_size(DType dtype) {
    for (const DTypeEntry& e : kDTypes) {
        if (e.dtype == dtype) return e.size;
    }
    return 0;
}

const TensorInfo* SafetensorsHeader::find(std::string_view name) const {
    for (const TensorInfo& t : tensors) {
        if (t.name == name) return &t;
    }
    return nullptr;
}

Result<uint64_t> safetensors_head_size(std::string_view first_bytes,
                                       const SafetensorsLimits& limits) {
    if (first_bytes.size() < 8) {
        return corrupt("file of " + std::to_string(first_bytes.size()) +
                       " bytes is too short for the 8-byte header length");
    }
    uint64_t header_length = 0;
    std::memcpy(&header_length, first_bytes.data(), 8);
    if (header_length > limits.max_header_bytes) {
        return corrupt("header length " + std::to_string(header_length) + " exceeds the limit of " +
                       std::to_string(limits.max_header_bytes) + " bytes");
    }
    return 8 + header_length;
}

Result<SafetensorsHeader> parse_safetensors(std::string_view file_bytes,
                                            const SafetensorsLimits& limits) {
    return parse_safetensors_header(file_bytes, file_bytes.size(), limits);
}

Result<SafetensorsHeader> parse_safetensors_header(std::string_view head, uint64_t file_size,
                                                   const SafetensorsLimits& limits) {
    if (head.size() > file_size) {
        return corrupt("the file's first bytes (" + std::to_string(head.size()) +
                       ") exceed its size (" + std::to_string(file_size) + ")");
    }
    SB_ASSIGN_OR_RETURN(uint64_t head_size, safetensors_head_size(head, limits));
    const uint64_t header_length = head_size - 8;
    if (head_size > file_size) {
        return corrupt("header length " + std::to_string(header_length) + " runs past the end of " +
                       "the " + std::to_string(file_size) + "-byte file (truncated?)");
    }
    if (head_size > head.size()) {
        return corrupt("need the first " + std::to_string(head_size) + " bytes of the file, got " +
                       std::to_string(head.size()));
    }
    std::string_view header_text = head.substr(8, header_length);
    if (header_text.empty() || header_text.front() != '{') {
        return corrupt("header must be a JSON object starting with '{'");
    }
    // The format pads the header with trailing spaces; nothing else may follow the object.
    size_t last = header_text.find_last_not_of(' ');
    header_text = header_text.substr(0, last + 1);

    json::ParseOptions options;
    options.max_bytes = limits.max_header_bytes;
    options.max_depth = 4;
    options.max_members =
        (limits.max_tensors + 1) * (3 + limits.max_rank + 2) + limits.max_metadata_entries;
    auto document = json::parse(header_text, options);
    if (!document.ok()) return corrupt("header: " + document.status().message());
    if (!document->is_object()) return corrupt("header must be a JSON object");

    SafetensorsHeader header;
    header.data_start = 8 + header_length;
    for (const auto& [name, entry] : document->as_object()) {
        if (name == kMetadataKey) {
            if (!entry.is_object()) return corrupt("__metadata__ must be an object");
            if (entry.as_object().size() > limits.max_metadata_entries) {
                return corrupt("__metadata__ has more than " +
                               std::to_string(limits.max_metadata_entries) + " entries");
            }
            for (const auto& [key, value] : entry.as_object()) {
                if (!value.is_string() ||
                    value.as_string().size() > limits.max_metadata_value_bytes ||
                    key.size() > limits.max_name_bytes) {
                    return corrupt("__metadata__ entry '" + key.substr(0, 64) +
                                   "' must be a string of at most " +
                                   std::to_string(limits.max_metadata_value_bytes) + " bytes");
                }
                header.metadata.emplace(key, value.as_string());
            }
            continue;
        }
        if (!valid_name(name, limits.max_name_bytes)) {
            return corrupt("tensor name '" + name.substr(0, 64) + "' is empty, longer than " +
                           std::to_string(limits.max_name_bytes) +
                           " bytes or not made of [A-Za-z0-9_.-]");
        }
        if (header.tensors.size() == limits.max_tensors) {
            return corrupt("more than " + std::to_string(limits.max_tensors) + " tensors");
        }
        SB_ASSIGN_OR_RETURN(TensorInfo info, parse_entry(name, entry, limits));
        header.tensors.push_back(std::move(info));
    }

    // Data order: sort by offsets, then demand one contiguous run from 0 to the end of file.
    std::sort(header.tensors.begin(), header.tensors.end(),
              [](const TensorInfo& a, const TensorInfo& b) {
                  return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
              });
    uint64_t position = 0;
    for (const TensorInfo& t : header.tensors) {
        if (t.begin != position) {
            return corrupt("tensor '" + t.name + "' starts at byte " + std::to_string(t.begin) +
                           " of the data, expected " + std::to_string(position) +
                           (t.begin < position ? " (overlaps the previous tensor)"
                                               : " (gap after the previous tensor)"));
        }
        position = t.end;
    }
    if (position > limits.max_data_bytes) {
        return corrupt("tensor data of " + std::to_string(position) +
                       " bytes exceeds the limit of " + std::to_string(limits.max_data_bytes));
    }
    uint64_t data_size = file_size - header.data_start;
    if (position != data_size) {
        return corrupt("tensors cover " + std::to_string(position) + " bytes but the file holds " +
                       std::to_string(data_size) + " bytes of data" +
                       (position < data_size ? " (trailing bytes)" : " (truncated?)"));
    }
    return header;
}

std::string_view tensor_bytes(std::string_view file_bytes, const SafetensorsHeader& header,
                              const TensorInfo& tensor) {
    return file_bytes.substr(header.data_start + tensor.begin, tensor.byte_size());
}

Result<std::string> write_safetensors(const std::map<std::string, TensorBytes>& tensors,
                                      const std::map<std::string, std::string>& metadata) {
    const SafetensorsLimits limits;
    json::Object header;
    uint64_t position = 0;
    for (const auto& [name, tensor] : tensors) {
        if (!valid_name(name, limits.max_name_bytes)) {
            return Status::invalid_argument("safetensors: cannot write tensor name '" + name +
                                            "' (use [A-Za-z0-9_.-], at most 256 bytes)");
        }
        auto expected = byte_count(tensor.shape, dtype_size(tensor.dtype));
        if (!expected || *expected != tensor.data.size()) {
            return Status::invalid_argument("safetensors: tensor '" + name + "' has " +
                                            std::to_string(tensor.data.size()) +
                                            " bytes of data for shape " + shape_text(tensor.shape));
        }
        json::Array shape(tensor.shape.begin(), tensor.shape.end());
        json::Object entry;
        entry["dtype"] = std::string(dtype_name(tensor.dtype));
        entry["shape"] = std::move(shape);
        entry["data_offsets"] = json::Array{position, position + tensor.data.size()};
        header[name] = std::move(entry);
        position += tensor.data.size();
    }
    if (!metadata.empty()) {
        json::Object meta;
        for (const auto& [key, value] : metadata) meta[key] = value;
        header[std::string(kMetadataKey)] = std::move(meta);
    }
    std::string header_text = json::dump(json::Value(std::move(header)));
    header_text.append((8 - header_text.size() % 8) % 8, ' ');

    std::string out;
    out.reserve(8 + header_text.size() + position);
    uint64_t header_length = header_text.size();
    out.append(reinterpret_cast<const char*>(&header_length), 8);
    out += header_text;
    for (const auto& [name, tensor] : tensors) out.append(tensor.data);
    return out;
}

}  // namespace sb::bundle
